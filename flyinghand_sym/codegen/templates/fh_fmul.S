/* fh_fmul: float multiply for the AVR kernels of flyinghand_sym (avr-gcc ABI: a in r25:r22,
 * b in r21:r18, the product in r25:r22; clobbers r0, r18-r27, r30, r31 and clears r1).
 *
 * avr-libc's __mulsf3 (about 155 cycles with the call, measured in simavr) rounds to nearest and
 * handles subnormals. This one (97 cycles) multiplies the 24-bit mantissas from the six byte
 * products of weight 2^16 and up, normalises and truncates: |error| < 5 units in the last place
 * (6e-7 relative: the dropped products a0 b1 + a1 b0 + a0 b0 < 2^25 + 2^16, the truncation < 1 ulp), subnormal
 * results and factors flush to +-0, overflow gives +-infinity, an infinite or NaN factor gives NaN
 * (the public wrappers turn any non-finite output into a non-zero status). Tested in simavr against
 * the exact product (tests/test_avr.py). */
        .section .text.fh_fmul,"ax",@progbits
        .global fh_fmul
        .type fh_fmul, @function
fh_fmul:
        mov r0, r25
        eor r0, r21
        bst r0, 7               ; T = sign of the product
        lsl r24
        rol r25                 ; r25 = exponent of a
        sec
        ror r24                 ; r24 = 1 m22..m16 of a (hidden bit)
        lsl r20
        rol r21                 ; r21 = exponent of b
        sec
        ror r20
        cpi r25, 0xFF
        brne .+2
        rjmp 8f
        cpi r21, 0xFF
        brne .+2
        rjmp 8f
        tst r25
        brne .+2
        rjmp 7f
        tst r21
        brne .+2
        rjmp 7f
        add r25, r21            ; e = ea + eb - 127 in r21:r25
        clr r21
        adc r21, r21
        subi r25, 127
        sbci r21, 0
        clr r30
        clr r31
        mul r22, r20            ; weight 2^16 (those of weight 2^8 and 1 are below half an ulp: dropped)
        movw r26, r0
        mul r23, r19
        add r26, r0
        adc r27, r1
        adc r30, r31
        mul r24, r18
        add r26, r0
        adc r27, r1
        adc r30, r31
        clr r22                 ; zero register from here
        mul r23, r20            ; weight 2^24
        add r27, r0
        adc r30, r1
        adc r31, r22
        mul r24, r19
        add r27, r0
        adc r30, r1
        adc r31, r22
        mul r24, r20            ; weight 2^32
        add r30, r0
        adc r31, r1
        sbrs r31, 7
        rjmp 1f
        subi r25, 0xFF          ; product in [2, 4): exponent + 1
        sbci r21, 0xFF
        rjmp 2f
1:      lsl r26
        rol r27
        rol r30
        rol r31
2:      tst r21
        brne 6f
        tst r25
        breq 7f
        cpi r25, 0xFF
        breq 5f
        lsl r31                 ; drop the hidden bit
        lsr r25
        ror r31                 ; exponent bit 0 on top of the mantissa
        bld r25, 7
        mov r24, r31
        mov r23, r30
        mov r22, r27
        clr r1
        ret
6:      sbrc r21, 7
        rjmp 7f
5:      ldi r25, 0x7F           ; overflow: +-infinity
        ldi r24, 0x80
        clr r23
        clr r22
        bld r25, 7
        clr r1
        ret
7:      clr r25                 ; zero, underflow (subnormals flush to zero): +-0
        clr r24
        clr r23
        clr r22
        bld r25, 7
        clr r1
        ret
8:      ldi r25, 0x7F           ; an infinite or NaN factor: NaN
        ldi r24, 0xC0
        clr r23
        clr r22
        clr r1
        ret
        .size fh_fmul, .-fh_fmul
