/* fh_fadd: float addition for the AVR kernels of flyinghand_sym (avr-gcc ABI: a in r25:r22,
 * b in r21:r18, the sum in r25:r22; clobbers r18-r27, r30, r31). The kernels subtract as
 * fh_fadd(a, -b).
 *
 * avr-libc's __addsf3 (about 145 cycles with the call on random operands, measured in simavr) rounds
 * to nearest. This one (about 110) orders the operands by magnitude, aligns the smaller one with a
 * guard byte (its bits below it are dropped), adds or subtracts, normalises and truncates the result.
 * It is faithful: the exact sum when that is a float, otherwise one of the two floats either side of it
 * (|error| < 1 unit in the last place; a difference can come out on the far side, as the smaller
 * operand was cut before the subtraction).
 * Special values: subnormal operands count as zeros of their sign (a sum of two zeros is -0 only when
 * both are negative, as IEEE 754), subnormal results flush to +0, an exact cancellation gives +0,
 * overflow gives +-infinity (an exact sum within 2^-31 above 2^128 may give the largest float, the
 * smaller operand cut), inf + (-inf) gives NaN, an infinite or NaN operand is otherwise returned as it
 * is (the public wrappers turn any non-finite output into a non-zero status). Tested in simavr against
 * the exact sum over the whole float range and every special value (tests/test_avr.py). */
        .section .text.fh_fadd,"ax",@progbits
        .global fh_fadd
        .type fh_fadd, @function
fh_fadd:
        mov r30, r25
        andi r30, 0x7F
        mov r31, r21
        andi r31, 0x7F
        cp r22, r18
        cpc r23, r19
        cpc r24, r20
        cpc r30, r31
        brsh 1f                 ; |a| >= |b|
        movw r26, r22           ; swap a and b
        movw r22, r18
        movw r18, r26
        movw r26, r24
        movw r24, r20
        movw r20, r26
1:      mov r30, r25
        eor r30, r21            ; bit 7: the signs differ
        bst r25, 7              ; T = sign of the result (that of the larger magnitude)
        lsl r24
        rol r25                 ; r25 = exponent of a
        lsl r20
        rol r21                 ; r21 = exponent of b
        cpi r25, 0xFF
        brne .+2
        rjmp .Ladd_special      ; a infinite or NaN
        tst r21
        brne .+2
        rjmp .Ladd_bzero        ; b zero or subnormal
        sec
        ror r24                 ; hidden bits
        sec
        ror r20
        mov r31, r25
        sub r31, r21            ; d = ea - eb >= 0
        cpi r31, 26
        brlo .+2
        rjmp 9f                 ; b below a's last place: a
        clr r26                 ; guard bytes
        clr r27
3:      cpi r31, 8
        brlo 4f
        mov r26, r18            ; shift b right by a byte
        mov r18, r19
        mov r19, r20
        clr r20
        subi r31, 8
        rjmp 3b
4:      tst r31
        breq 5f
        lsr r20
        ror r19
        ror r18
        ror r26
        dec r31
        rjmp 4b
5:      sbrc r30, 7
        rjmp 6f
        add r27, r26            ; same signs: add
        adc r22, r18
        adc r23, r19
        adc r24, r20
        brcc 9f
        ror r24                 ; carry: one place right, exponent + 1
        ror r23
        ror r22
        inc r25
        cpi r25, 0xFF
        brne 9f
        ldi r24, 0x80           ; overflow: +-infinity
        clr r23
        clr r22
        rjmp 9f
6:      sub r27, r26            ; signs differ: subtract the smaller magnitude
        sbc r22, r18
        sbc r23, r19
        sbc r24, r20
        mov r31, r22
        or r31, r23
        or r31, r24
        or r31, r27
        breq 8f                 ; exact cancellation: +0
7:      sbrc r24, 7
        rjmp 9f
        lsl r27                 ; normalise
        rol r22
        rol r23
        rol r24
        dec r25
        brne 7b
8:      clr r25                 ; zero or underflow: +0
        clr r24
        clr r23
        clr r22
        ret
.Ladd_bzero:
        tst r25
        brne 2f                 ; a normal: a
        clr r22                 ; both count as zero: +0, or -0 when both are negative
        clr r23
        clr r24
        clr r25
        sbrs r30, 7
        bld r25, 7
        ret
.Ladd_special:
        cpi r21, 0xFF
        brne 2f                 ; b finite: a
        sbrs r30, 7
        rjmp 2f                 ; the same signs: a (inf + inf, or a NaN)
        ldi r25, 0x7F           ; inf + (-inf), or a NaN: NaN
        ldi r24, 0xC0
        clr r23
        clr r22
        ret
2:      lsr r25                 ; return a as it came (undo the unpacking)
        ror r24
        bld r25, 7
        ret
9:      lsl r24                 ; pack: drop the hidden bit, truncate the guard byte
        lsr r25
        ror r24
        bld r25, 7
        ret
        .size fh_fadd, .-fh_fadd

/* fh_twice: 2 x (exactly x + x) by one on the exponent, for the kernels' (2.*x) (avr-libc multiplies:
 * about 150 cycles). Zero and subnormal operands give +0 (as fh_fadd), an infinite or NaN one is
 * returned as it is, overflow gives +-infinity. Clobbers r0, r26. */
        .section .text.fh_twice,"ax",@progbits
        .global fh_twice
        .type fh_twice, @function
fh_twice:
        mov r0, r24
        lsl r0                  ; carry = exponent bit 0
        mov r26, r25
        rol r26                 ; r26 = exponent
        tst r26
        breq 2f
        cpi r26, 0xFF
        breq 1f                 ; infinite or NaN: as it is
        cpi r26, 0xFE
        breq 3f
        subi r24, 0x80          ; exponent + 1: 0x80 added to r25:r24
        sbci r25, 0xFF
1:      ret
2:      clr r22                 ; zero or subnormal: +0
        clr r23
        clr r24
        clr r25
        ret
3:      andi r25, 0x80          ; overflow: +-infinity
        ori r25, 0x7F
        ldi r24, 0x80
        clr r23
        clr r22
        ret
        .size fh_twice, .-fh_twice
