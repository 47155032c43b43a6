/* fh_fsqrt: float square root for the AVR kernels of flyinghand_sym (avr-gcc ABI: x in r25:r22, the
 * result in r25:r22; clobbers r0, r18-r21, r26, r27, r30, r31 and clears r1).
 *
 * avr-libc takes about 507 cycles. Here the radicand's mantissa M in [1, 4) (Q2.22: m, or 2 m for an
 * odd unbiased exponent, whose halving the result's exponent takes) gets a seed y0 of 1 / sqrt(M)
 * (Q1.15) by linear interpolation in a 96-entry table over M's top 7 bits, then one Goldschmidt step:
 * g0 = M y0, r = 1/2 - g0 y0 / 2, g1 = g0 + g0 r (Q1.23), every product the floor of the exact one,
 * clipped to [1, 2). codegen/fast_sqrt.py models it bit for bit; the model on every mantissa of both
 * exponent parities bounds the error below 2.3 units in the last place; a power of 4 is exact.
 * +0 and subnormals give +0, -0 and negative subnormals -0, a negative number or NaN gives NaN, +inf
 * gives +inf. Tested in simavr against the model and the exact root (tests/test_avr.py). */

        /* the bytes 1 to 4 of the 40-bit product of r24:r23:r22 and r19:r18 in r31:r30:r27:r26 (byte 0,
         * a single partial product's low byte, dropped: the floor is exact); r20 holds zero */
        .macro FSQ_MUL24x16
        mul r22, r18
        mov r26, r1
        clr r27
        clr r30
        clr r31
        mul r23, r18
        add r26, r0
        adc r27, r1
        mul r22, r19
        add r26, r0
        adc r27, r1
        adc r30, r20
        mul r24, r18
        add r27, r0
        adc r30, r1
        adc r31, r20
        mul r23, r19
        add r27, r0
        adc r30, r1
        adc r31, r20
        mul r24, r19
        add r30, r0
        adc r31, r1
        .endm

        .section .text.fh_fsqrt,"ax",@progbits
        .global fh_fsqrt
        .type fh_fsqrt, @function
fh_fsqrt:
        mov r26, r24
        lsl r26                 ; carry = exponent bit 0
        mov r27, r25
        rol r27                 ; r27 = biased exponent e, carry = sign
        brcc 0f
        rjmp .Lsq_negative
0:      tst r27
        brne 1f
        rjmp .Lsq_zero          ; +0 or subnormal: +0
1:      cpi r27, 0xFF
        brne 2f
        ret                     ; +inf: +inf, NaN: NaN (as it came)
2:      ori r24, 0x80           ; m with its hidden bit (Q1.23)
        sbrs r27, 0
        rjmp 3f
        lsr r24                 ; e odd (the unbiased exponent even): M = m in Q2.22
        ror r23
        ror r22
        inc r27
3:      lsr r27
        subi r27, -63           ; the result's exponent (e + (e & 1)) / 2 + 63
        mov r21, r27
        mov r30, r24            ; the seed: entry j = M >> 17 (32 .. 127) at 4 (j - 32)
        andi r30, 0xFE
        clr r31
        lsl r30
        rol r31
        subi r30, lo8(-(.Lsq_table - 128))
        sbci r31, hi8(-(.Lsq_table - 128))
        lpm r18, Z+             ; A (Q1.15)
        lpm r19, Z+
        lpm r20, Z+             ; B, the drop over the interval
        lpm r26, Z
        mov r27, r23            ; delta = bits 16..9 of M, the offset in the interval
        lsr r27
        sbrc r24, 0
        ori r27, 0x80
        mul r20, r27
        mov r30, r1
        mul r26, r27
        add r30, r0
        clr r31
        adc r31, r1             ; (B delta) >> 8
        sub r18, r30
        sbc r19, r31            ; y0 = A - (B delta) >> 8: r19:r18
        clr r20                 ; zero from here
        FSQ_MUL24x16            ; g0 = (M y0) >> 14 ...
        lsl r26
        rol r27
        rol r30
        rol r31
        lsl r26
        rol r27
        rol r30
        rol r31
        mov r22, r27            ; ... (Q1.23, below 2 by the table) in r24:r23:r22
        mov r23, r30
        mov r24, r31
        FSQ_MUL24x16            ; t = (g0 y0) >> 15 ...
        lsl r26
        rol r27
        rol r30
        rol r31                 ; ... in r31:r30:r27 (Q0.24, about 1/2)
        com r30                 ; r = 2^23 - t: |r| < 2^15, so its low 16 bits in r30:r27
        neg r27
        sbci r30, 0xFF
        mov r19, r30            ; corr = (g0 r) >> 24, r signed: its high byte and g2 where mulsu
        mov r18, r24            ; takes them (r16-r23)
        mul r22, r27            ; g0 R0, weight 0
        mov r26, r1
        clr r31
        clr r25
        clr r30
        mul r23, r27            ; g1 R0, weight 1
        add r26, r0
        adc r31, r1
        mul r24, r27            ; g2 R0, weight 2
        add r31, r0
        adc r25, r1
        mulsu r19, r22          ; R1 g0, weight 1 (signed; carry = its sign)
        sbc r20, r20
        add r26, r0
        adc r31, r1
        adc r25, r20
        adc r30, r20
        mulsu r19, r23          ; R1 g1, weight 2
        sbc r20, r20
        add r31, r0
        adc r25, r1
        adc r30, r20
        mulsu r19, r18          ; R1 g2, weight 3
        add r25, r0
        adc r30, r1             ; corr (signed) in r30:r25
        clr r20
        sbrc r30, 7
        rjmp 5f
        add r22, r25            ; g1 = g0 + corr, corr >= 0
        adc r23, r30
        adc r24, r20
        brcc 6f
        ldi r22, 0xFF           ; 2 or above: the largest mantissa below 2
        ldi r23, 0xFF
        ldi r24, 0xFF
        rjmp 6f
5:      add r22, r25            ; corr < 0
        adc r23, r30
        ldi r31, 0xFF
        adc r24, r31
        sbrc r24, 7
        rjmp 6f
        ldi r24, 0x80           ; below 1: 1
        clr r23
        clr r22
6:      lsl r24                 ; drop the hidden bit
        lsr r21
        ror r24                 ; exponent bit 0 on top of the mantissa
        mov r25, r21
        clr r1
        ret
.Lsq_negative:
        tst r27
        brne 7f
        clr r22                 ; -0 or a negative subnormal: -0
        clr r23
        clr r24
        ldi r25, 0x80
        ret
7:      ldi r25, 0x7F           ; below zero or NaN: NaN
        ldi r24, 0xC0
        clr r23
        clr r22
        ret
.Lsq_zero:
        clr r22
        clr r23
        clr r24
        clr r25
        ret
        .size fh_fsqrt, .-fh_fsqrt

        .section .progmem.fh_fsqrt,"a",@progbits
.Lsq_table:                     /* A (Q1.15), B per interval j = 32 .. 127: codegen/fast_sqrt.py */
        .byte 0x00, 0x80, 0xF4, 0x01, 0x0A, 0x7E, 0xDE, 0x01, 0x2C, 0x7C, 0xC9, 0x01, 0x63, 0x7A, 0xB6, 0x01
        .byte 0xAD, 0x78, 0xA4, 0x01, 0x09, 0x77, 0x94, 0x01, 0x75, 0x75, 0x84, 0x01, 0xF1, 0x73, 0x75, 0x01
        .byte 0x7C, 0x72, 0x68, 0x01, 0x14, 0x71, 0x5B, 0x01, 0xBA, 0x6F, 0x4F, 0x01, 0x6B, 0x6E, 0x43, 0x01
        .byte 0x28, 0x6D, 0x38, 0x01, 0xF0, 0x6B, 0x2E, 0x01, 0xC2, 0x6A, 0x24, 0x01, 0x9E, 0x69, 0x1B, 0x01
        .byte 0x82, 0x68, 0x12, 0x01, 0x70, 0x67, 0x0A, 0x01, 0x66, 0x66, 0x02, 0x01, 0x64, 0x65, 0xFB, 0x00
        .byte 0x69, 0x64, 0xF4, 0x00, 0x75, 0x63, 0xED, 0x00, 0x88, 0x62, 0xE6, 0x00, 0xA2, 0x61, 0xE0, 0x00
        .byte 0xC2, 0x60, 0xDA, 0x00, 0xE8, 0x5F, 0xD5, 0x00, 0x13, 0x5F, 0xCF, 0x00, 0x44, 0x5E, 0xCA, 0x00
        .byte 0x7A, 0x5D, 0xC5, 0x00, 0xB5, 0x5C, 0xC0, 0x00, 0xF5, 0x5B, 0xBC, 0x00, 0x39, 0x5B, 0xB7, 0x00
        .byte 0x82, 0x5A, 0xB3, 0x00, 0xCF, 0x59, 0xAF, 0x00, 0x20, 0x59, 0xAB, 0x00, 0x76, 0x58, 0xA7, 0x00
        .byte 0xCE, 0x57, 0xA3, 0x00, 0x2B, 0x57, 0xA0, 0x00, 0x8B, 0x56, 0x9D, 0x00, 0xEE, 0x55, 0x99, 0x00
        .byte 0x55, 0x55, 0x96, 0x00, 0xBF, 0x54, 0x93, 0x00, 0x2C, 0x54, 0x90, 0x00, 0x9C, 0x53, 0x8D, 0x00
        .byte 0x0F, 0x53, 0x8B, 0x00, 0x84, 0x52, 0x88, 0x00, 0xFC, 0x51, 0x85, 0x00, 0x77, 0x51, 0x83, 0x00
        .byte 0xF4, 0x50, 0x80, 0x00, 0x74, 0x50, 0x7E, 0x00, 0xF6, 0x4F, 0x7C, 0x00, 0x7A, 0x4F, 0x79, 0x00
        .byte 0x01, 0x4F, 0x77, 0x00, 0x89, 0x4E, 0x75, 0x00, 0x14, 0x4E, 0x73, 0x00, 0xA1, 0x4D, 0x71, 0x00
        .byte 0x30, 0x4D, 0x6F, 0x00, 0xC0, 0x4C, 0x6D, 0x00, 0x53, 0x4C, 0x6C, 0x00, 0xE7, 0x4B, 0x6A, 0x00
        .byte 0x7D, 0x4B, 0x68, 0x00, 0x15, 0x4B, 0x67, 0x00, 0xAF, 0x4A, 0x65, 0x00, 0x4A, 0x4A, 0x63, 0x00
        .byte 0xE7, 0x49, 0x62, 0x00, 0x85, 0x49, 0x60, 0x00, 0x24, 0x49, 0x5F, 0x00, 0xC6, 0x48, 0x5D, 0x00
        .byte 0x68, 0x48, 0x5C, 0x00, 0x0C, 0x48, 0x5B, 0x00, 0xB2, 0x47, 0x59, 0x00, 0x58, 0x47, 0x58, 0x00
        .byte 0x00, 0x47, 0x57, 0x00, 0xAA, 0x46, 0x56, 0x00, 0x54, 0x46, 0x54, 0x00, 0x00, 0x46, 0x53, 0x00
        .byte 0xAD, 0x45, 0x52, 0x00, 0x5B, 0x45, 0x51, 0x00, 0x0A, 0x45, 0x50, 0x00, 0xBA, 0x44, 0x4F, 0x00
        .byte 0x6B, 0x44, 0x4E, 0x00, 0x1D, 0x44, 0x4D, 0x00, 0xD1, 0x43, 0x4C, 0x00, 0x85, 0x43, 0x4B, 0x00
        .byte 0x3B, 0x43, 0x4A, 0x00, 0xF1, 0x42, 0x49, 0x00, 0xA8, 0x42, 0x48, 0x00, 0x60, 0x42, 0x47, 0x00
        .byte 0x19, 0x42, 0x46, 0x00, 0xD3, 0x41, 0x45, 0x00, 0x8E, 0x41, 0x44, 0x00, 0x4A, 0x41, 0x44, 0x00
        .byte 0x06, 0x41, 0x43, 0x00, 0xC3, 0x40, 0x42, 0x00, 0x81, 0x40, 0x41, 0x00, 0x3E, 0x40, 0x40, 0x00
