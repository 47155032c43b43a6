/* fh_fmul and fh_fma: float multiply and fused multiply-add for the AVR kernels of flyinghand_sym
 * (avr-gcc ABI: a in r25:r22, b in r21:r18, c in r17:r14 (read only), the result in r25:r22; clobber
 * r0, r18-r27, r30, r31 and clear r1).
 *
 * The product (both): the 24-bit mantissas multiplied from the six byte products of weight 2^16 and up
 * (the dropped a0 b1 + a1 b0 + a0 b0 < 2^25 + 2^16, below 2^-21 of the product), normalised to 32 bits.
 * fh_fmul(a, b) (97 cycles, avr-libc's __mulsf3 about 155) truncates it: |error| < 5 units in the last
 * place. fh_fma(a, b, c) = a b + c (about 150 cycles against about 207 for the two calls) adds c to the
 * 32-bit product without rounding it first: c is aligned to the larger magnitude, the bits below 2^-32
 * of it are dropped, the sum is normalised and truncated: |error| < 2^-21 |a b| + 2 ulp of the result.
 * Both bounds hold for results between the smallest normal 2^-126 and the largest float.
 * The ends of the range: a subnormal operand counts as zero; a product below 2^-126 is zero (fh_fmul
 * gives +-0, fh_fma c as it is), and so is one within 2^-21 above 2^-126 (the product as computed, with
 * the dropped partial products, can fall below it); fh_fma's results below 2^-126 flush to +0. A product
 * or sum at or above 2^128 gives +-infinity, except within 2^-21 above 2^128, where the truncated product
 * can still be finite, within the bound of 2^128 (as round-towards-zero gives the largest float).
 * Special values: an infinite or NaN factor gives NaN (a zero factor included); fh_fma returns an
 * infinite or NaN c as it is, also when a b overflows, except inf - inf (a b overflowing to the opposite
 * infinity of c), which gives NaN. The public wrappers turn any non-finite output into a non-zero status.
 * Tested in simavr against the exact results over the whole float range and every special value in
 * every operand (tests/test_avr.py). */

        /* sign in T, a and b unpacked, the normalised 32-bit product in r31:r30:r27:r26, its biased
         * exponent in r21:r25 (16 bits, not yet range-checked) */
        .macro FH_PRODUCT nan, zero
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
        rjmp \nan
        cpi r21, 0xFF
        brne .+2
        rjmp \nan
        tst r25
        brne .+2
        rjmp \zero
        tst r21
        brne .+2
        rjmp \zero
        add r25, r21            ; e = ea + eb - 127 in r21:r25
        clr r21
        adc r21, r21
        subi r25, 127
        sbci r21, 0
        clr r30
        clr r31
        mul r22, r20            ; weight 2^16 (those of weight 2^8 and 1 are dropped)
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
2:
        .endm

        /* c's aligned mantissa r21:r20:r19:r18 one place right */
        .macro FH_SHR1
        lsr r21
        ror r20
        ror r19
        ror r18
        .endm

        /* r25:r22 = the float of sign T, exponent r25 (1..254) and mantissa r31:r30:r27 (truncated) */
        .macro FH_PACK
        lsl r31                 ; drop the hidden bit
        lsr r25
        ror r31                 ; exponent bit 0 on top of the mantissa
        bld r25, 7
        mov r24, r31
        mov r23, r30
        mov r22, r27
        clr r1
        ret
        .endm

        .section .text.fh_fmul,"ax",@progbits      /* both functions: they share their tails */
        .global fh_fmul
        .type fh_fmul, @function
fh_fmul:
        FH_PRODUCT .Lmul_nan, .Lmul_zero
        tst r21
        brne .Lmul_range
        tst r25
        breq .Lmul_zero
        cpi r25, 0xFF
        breq .Lmul_inf
        FH_PACK
.Lmul_range:
        sbrc r21, 7
        rjmp .Lmul_zero
.Lmul_inf:
        ldi r25, 0x7F           ; overflow: +-infinity
        ldi r24, 0x80
        clr r23
        clr r22
        bld r25, 7
        clr r1
        ret
.Lmul_zero:
        clr r25                 ; zero, underflow (subnormals flush to zero): +-0
        clr r24
        clr r23
        clr r22
        bld r25, 7
        clr r1
        ret
.Lmul_nan:
        ldi r25, 0x7F           ; an infinite or NaN factor: NaN
        ldi r24, 0xC0
        clr r23
        clr r22
        clr r1
        ret
        .size fh_fmul, .-fh_fmul

        .global fh_fma
        .type fh_fma, @function
fh_fma:
        FH_PRODUCT .Lfma_nan, .Lfma_c
        tst r21
        breq .+2
        rjmp .Lfma_range
        tst r25
        brne .+2
        rjmp .Lfma_c            ; the product underflows: c
        cpi r25, 0xFF
        brne .+2
        rjmp .Lfma_inf
        mov r0, r17             ; bit 7: sign of c
        mov r23, r16
        lsl r23                 ; carry = exponent bit 0 of c
        mov r24, r17
        rol r24                 ; r24 = exponent of c
        cpi r24, 0xFF
        brne .+2
        rjmp .Lfma_c            ; c infinite or NaN: c
        tst r24
        brne .+2
        rjmp .Lfma_pack         ; c zero or subnormal: the product
        mov r21, r16
        ori r21, 0x80           ; c's mantissa with its hidden bit and a zero guard byte: r21:r20:r19:r18
        mov r20, r15
        mov r19, r14
        clr r18
        clr r1
        bld r1, 7               ; r1 bit 7: sign of the product
        mov r23, r0
        eor r23, r1             ; r23 bit 7: the signs differ
        cp r25, r24
        brne 3f
        cp r26, r18
        cpc r27, r19
        cpc r30, r20
        cpc r31, r21
3:      brsh 4f                 ; |a b| >= |c|: the product is the larger
        bst r0, 7               ; |c| larger: its sign, and swap the two
        movw r0, r18
        movw r18, r26
        movw r26, r0
        movw r0, r20
        movw r20, r30
        movw r30, r0
        mov r0, r25
        mov r25, r24
        mov r24, r0
4:      mov r22, r25
        sub r22, r24            ; d = e_large - e_small >= 0
        cpi r22, 32
        brlo 5f
        rjmp .Lfma_pack         ; the smaller is below the larger's 32 bits
5:      cpi r22, 8
        brlo 6f
        mov r18, r19            ; align by a byte
        mov r19, r20
        mov r20, r21
        clr r21
        subi r22, 8
        rjmp 5b
6:      sbrs r22, 2             ; then by 4, 2 and 1 bits as d has them
        rjmp 61f
        FH_SHR1
        FH_SHR1
        FH_SHR1
        FH_SHR1
61:     sbrs r22, 1
        rjmp 62f
        FH_SHR1
        FH_SHR1
62:     sbrs r22, 0
        rjmp 7f
        FH_SHR1
7:      sbrc r23, 7
        rjmp 8f
        add r26, r18            ; same signs: add
        adc r27, r19
        adc r30, r20
        adc r31, r21
        brcc .Lfma_pack
        ror r31                 ; carry: one place right, exponent + 1
        ror r30
        ror r27
        ror r26
        inc r25
        cpi r25, 0xFF
        brne .Lfma_pack
        rjmp .Lmul_inf          ; the sum overflows (c finite): +-infinity
8:      sub r26, r18            ; signs differ: subtract the smaller magnitude
        sbc r27, r19
        sbc r30, r20
        sbc r31, r21
        mov r22, r26
        or r22, r27
        or r22, r30
        or r22, r31
        breq .Lfma_zero         ; exact cancellation: +0
9:      tst r31
        brne 10f
        mov r31, r30            ; normalise by a byte
        mov r30, r27
        mov r27, r26
        clr r26
        subi r25, 8
        brcs .Lfma_zero
        breq .Lfma_zero
        rjmp 9b
10:     sbrc r31, 7
        rjmp .Lfma_pack
        lsl r26                 ; normalise
        rol r27
        rol r30
        rol r31
        dec r25
        brne 10b
        rjmp .Lfma_zero         ; underflow
.Lfma_pack:
        FH_PACK
.Lfma_range:
        sbrc r21, 7
        rjmp .Lfma_c            ; the product underflows: c
.Lfma_inf:
        mov r23, r16            ; the product overflows: +-infinity, unless c is infinite or NaN
        lsl r23
        mov r24, r17
        rol r24                 ; r24 = exponent of c
        cpi r24, 0xFF
        breq .+2
        rjmp .Lmul_inf          ; c finite: +-infinity
        mov r23, r16
        andi r23, 0x7F
        or r23, r15
        or r23, r14
        breq .+2
        rjmp .Lfma_c            ; c NaN: c
        clr r23
        bld r23, 7
        eor r23, r17            ; bit 7: c's infinity is of the other sign
        brpl .Lfma_c            ; the same infinity: c
        rjmp .Lmul_nan          ; inf - inf: NaN
.Lfma_zero:
        clr r25                 ; zero or underflow: +0
        clr r24
        clr r23
        clr r22
        clr r1
        ret
.Lfma_c:
        movw r22, r14           ; c as it came
        movw r24, r16
        clr r1
        ret
.Lfma_nan:
        rjmp .Lmul_nan          ; an infinite or NaN factor: NaN
        .size fh_fma, .-fh_fma
