/* fh_fmax, fh_fmin, fh_flt and fh_fle: float maximum, minimum and compares for the AVR kernels of
 * flyinghand_sym (avr-gcc ABI: x in r25:r22, y in r21:r18, the result in r25:r22; clobber r0, r26,
 * r27; r1 stays zero), and fh_finite, the public wrappers' test of their inputs and outputs.
 *
 * fh_fmax(x, y) and fh_fmin(x, y) are IEEE 754-2019 maximum and minimum: -0 < +0 (fh_fmax(-0, +0) =
 * +0, fh_fmin(+0, -0) = -0) and NaN when either operand is NaN, where C99's fmax/fmin return the other operand: a NaN met by a clip then reaches the
 * outputs and the public wrappers' finiteness test turns it into a non-zero status, instead of leaving
 * the library as a finite, clipped value. fh_flt(x, y) and fh_fle(x, y) are x < y and x <= y as the
 * float 1 or 0 (0 when either is NaN; -0 equals +0), the value CasADi's kernels store for a compare.
 * Ordering on the bits: two floats of the same sign compare as their unsigned words (reversed when
 * negative); the NaN tests only run when an exponent is all ones. Tested in simavr, bit for bit, on
 * special values and random pairs (tests/test_avr.py). */

        /* to \nan when the float in \b3:\b2:\b1:\b0 (b0 in r16-r31) is a NaN: |x| > 0x7F800000 */
        .macro FH_IFNAN b3, b2, b1, b0, nan
        mov r26, \b3
        andi r26, 0x7F
        cpi \b0, 0x01
        clr r27
        cpc \b1, r27
        ldi r27, 0x80
        cpc \b2, r27
        ldi r27, 0x7F
        cpc r26, r27
        brlo .+2
        rjmp \nan
        .endm

        /* carry = (x < y) for two non-NaN floats x = \x3:\x0 and y = \y3:\y0 (-0 equals +0, or with
         * \zeros = 1 -0 < +0, the order of IEEE 754-2019 maximum and minimum) */
        .macro FH_LESS zeros, x3, x2, x1, x0, y3, y2, y1, y0
        mov r0, \x3
        eor r0, \y3
        brmi 2f                 ; the signs differ
        sbrc \x3, 7
        rjmp 1f
        cp \x0, \y0             ; both positive: x < y as words
        cpc \x1, \y1
        cpc \x2, \y2
        cpc \x3, \y3
        rjmp 4f
1:      cp \y0, \x0             ; both negative: |y| < |x|
        cpc \y1, \x1
        cpc \y2, \x2
        cpc \y3, \x3
        rjmp 4f
2:      clc
        sbrs \x3, 7
        rjmp 4f                 ; x positive, y negative: not less
        .if \zeros
        sec                     ; x negative, y positive: less (-0 < +0)
        .else
        mov r0, \x3             ; x negative, y positive: less unless both are zero
        or r0, \y3
        lsl r0
        or r0, \x2
        or r0, \y2
        or r0, \x1
        or r0, \y1
        or r0, \x0
        or r0, \y0
        clc
        breq 4f
        sec
        .endif
4:
        .endm

        /* the exponent of the float with top bytes \b3:\b2 in r27, Z set when it is 0xFF (inf or NaN) */
        .macro FH_EXPONENT b3, b2
        mov r26, \b2
        lsl r26
        mov r27, \b3
        rol r27
        cpi r27, 0xFF
        .endm

        /* carry = (x < y) with x in r25:r22 and y in r21:r18, or (y < x) with \swap = 1, after the
         * jump to \nanx when x is NaN and to \nany when y is */
        .macro FH_ORDER swap, zeros, nanx, nany
        FH_EXPONENT r25, r24
        breq 7f
        FH_EXPONENT r21, r20
        breq 7f
        rjmp 8f
7:      FH_IFNAN r25, r24, r23, r22, \nanx  ; an exponent 0xFF: a NaN decides, infinities compare
        FH_IFNAN r21, r20, r19, r18, \nany
8:
        .if \swap
        FH_LESS \zeros, r21, r20, r19, r18, r25, r24, r23, r22
        .else
        FH_LESS \zeros, r25, r24, r23, r22, r21, r20, r19, r18
        .endif
        .endm

        .section .text.fh_fmax,"ax",@progbits
        .global fh_fmax
        .type fh_fmax, @function
fh_fmax:
        FH_ORDER 0, 1, .Lret_x, .Lret_y
        brcs .Lret_y            ; x < y: y
.Lret_x:
        ret
.Lret_y:
        movw r22, r18
        movw r24, r20
        ret
        .size fh_fmax, .-fh_fmax

        .global fh_fmin
        .type fh_fmin, @function
fh_fmin:
        FH_ORDER 1, 1, .Lret_x, .Lret_y
        brcs 5f
        ret
5:      rjmp .Lret_y            ; y < x: y
        .size fh_fmin, .-fh_fmin

        .section .text.fh_flt,"ax",@progbits
        .global fh_flt
        .type fh_flt, @function
fh_flt:
        FH_ORDER 0, 0, .Lfalse, .Lfalse
        brcs .Ltrue
.Lfalse:
        clr r22                 ; 0.0f
        clr r23
        movw r24, r22
        ret
.Ltrue:
        clr r22                 ; 1.0f = 0x3F800000
        clr r23
        ldi r24, 0x80
        ldi r25, 0x3F
        ret
        .size fh_flt, .-fh_flt

        .global fh_fle
        .type fh_fle, @function
fh_fle:
        FH_ORDER 1, 0, .Lfalse, .Lfalse
        brcs 5f
        rjmp .Ltrue             ; not y < x: x <= y
5:      rjmp .Lfalse
        .size fh_fle, .-fh_fle

        /* unsigned char fh_finite(const float *x, unsigned char n) (x in r25:r24, n in r22): 1 when
         * every one of the n floats at x is finite (its exponent bits 30..23 are not all ones), else 0
         * (in r24; clobbers r25, r30, r31). About 13 cycles a float. */
        .section .text.fh_finite,"ax",@progbits
        .global fh_finite
        .type fh_finite, @function
fh_finite:
        movw r30, r24
        tst r22
        breq 2f
1:      ldd r24, Z+2
        ldd r25, Z+3
        adiw r30, 4
        lsl r24
        rol r25                 ; the exponent
        cpi r25, 0xFF
        breq 3f
        dec r22
        brne 1b
2:      ldi r24, 1
        ret
3:      clr r24
        ret
        .size fh_finite, .-fh_finite
