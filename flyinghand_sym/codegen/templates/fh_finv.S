/* fh_finv: float reciprocal for the AVR kernels of flyinghand_sym (avr-gcc ABI: x in r25:r22, 1/x in
 * r25:r22; clobbers r0, r18-r27, r30, r31, clears r1; saves r2-r5). The kernels divide as
 * fh_fmul(a, fh_finv(b)).
 *
 * avr-libc divides in about 505 cycles. Here the mantissa m in [1/2, 1) (Q0.24) gets a seed y0 of its
 * reciprocal from a 64-entry table (y0 = round(128 / (1/2 + (j + 1/2) / 128)) / 128 for the 6 bits j
 * after the leading one: |y0 m - 1| < 2^-6.79) and two Newton steps y <- y (2 - m y) in Q1.23: the
 * first on the top 16 bits of m (|y1 m - 1| < 2^-13.58 + 2^-15 < 2^-12.9), the second on all 24 with
 * each product truncated to its top 24 bits (the dropped lowest byte product included): the exact
 * step leaves |y m - 1| < 2^-25.8, the arithmetic < 2.1 units of 2^-23, so |error| < 3 units in the
 * last place of the result. A power of two is exact. Zero and subnormal operands give +-infinity, an
 * infinite one +-0, NaN gives NaN, a result below the normal range flushes to +-0. Tested in simavr
 * against the exact reciprocal (tests/test_avr.py). */
#include "fh_mul24.inc"

        /* one Newton step on y = r20:r19:r18 (Q1.23) for m = r24:r23:r22 (Q0.24) */
        .macro NEWTON
        MUL24HI r2, r22, r23, r24, r18, r19, r20   ; t = m y, truncated: r31:r30:r27 (Q1.23)
        com r31                 ; r = 2 - t: the 24-bit two's complement of t
        com r30
        neg r27
        sbci r30, 0xFF
        sbci r31, 0xFF
        mov r3, r27
        mov r4, r30
        mov r5, r31
        MUL24HI r2, r18, r19, r20, r3, r4, r5      ; y r (Q2.46)
        lsl r26                 ; bits 23 and up: Q1.23
        rol r27
        rol r30
        rol r31
        brcc 1f
        ldi r27, 0xFF           ; y r >= 2 cannot come from a converging step: saturate
        ldi r30, 0xFF
        ldi r31, 0xFF
1:      mov r18, r27
        mov r19, r30
        mov r20, r31
        .endm

        .section .text.fh_finv,"ax",@progbits
        .global fh_finv
        .type fh_finv, @function
fh_finv:
        push r2
        push r3
        push r4
        push r5
        clr r2
        bst r25, 7              ; T = sign
        lsl r24
        rol r25                 ; r25 = biased exponent e
        sec
        ror r24                 ; r24:r22 = m with its hidden bit
        cpi r25, 0xFF
        brne 1f
        mov r26, r24            ; infinite or NaN
        andi r26, 0x7F
        or r26, r23
        or r26, r22
        breq 11f
        rjmp .Linv_nan
11:     rjmp .Linv_zero         ; 1 / +-inf = +-0
1:      tst r25
        brne 2f
        rjmp .Linv_inf          ; zero or subnormal: +-inf
2:      cpi r25, 254
        brlo 3f
        rjmp .Linv_zero         ; e >= 254: below the normal range
3:      ldi r26, 253
        sub r26, r25            ; the result's exponent: 253 - e (254 - e for a power of two)
        cpi r24, 0x80
        cpc r23, r2
        cpc r22, r2
        brne 4f
        inc r26                 ; a power of two: mantissa 1, exact
        mov r25, r26
        rjmp .Linv_pack
4:      tst r26
        brne 5f
        rjmp .Linv_zero         ; e = 253: a subnormal result
5:      mov r25, r26
        mov r30, r24            ; the seed from the 6 bits after the leading one
        andi r30, 0x7F
        lsr r30
        clr r31
        subi r30, lo8(-(.Linv_seed))
        sbci r31, hi8(-(.Linv_seed))
        lpm r20, Z              ; y0 = r20 / 128
        mul r23, r20            ; the first step to 2^-12 on 16 bits of m: t = m y0 = (m2:m1 y0) / 2^23
        mov r26, r0
        mov r27, r1
        mul r24, r20
        add r27, r0
        mov r30, r1
        adc r30, r2
        com r30                 ; r = 2 - t: the 24-bit two's complement of t (Q1.23)
        com r27
        neg r26
        sbci r27, 0xFF
        sbci r30, 0xFF
        mul r20, r26            ; y1 = y0 r = (y0 r) / 2^7 in Q1.23
        mov r21, r0
        mov r18, r1
        mul r20, r30
        mov r19, r0
        mov r31, r1
        mul r20, r27
        add r18, r0
        adc r19, r1
        adc r31, r2
        lsl r21
        rol r18
        rol r19
        rol r31
        mov r20, r31
        brcc 7f
        ldi r18, 0xFF           ; y1 >= 2 (m just above 1/2): saturate
        ldi r19, 0xFF
        ldi r20, 0xFF
7:      NEWTON                  ; the second step on all 24 bits
        sbrc r20, 7             ; y < 1 (m just below 1, truncated): normalise
        rjmp 6f
        lsl r18
        rol r19
        rol r20
        dec r25
        brne 6f
        rjmp .Linv_zero
6:      mov r24, r20
        mov r23, r19
        mov r22, r18
.Linv_pack:                     ; sign T, exponent r25, mantissa r24:r22 with its leading one
        lsl r24
        lsr r25
        ror r24
        bld r25, 7
        rjmp .Linv_out
.Linv_zero:
        clr r22
        clr r23
        clr r24
        clr r25
        bld r25, 7
        rjmp .Linv_out
.Linv_inf:
        ldi r25, 0x7F
        ldi r24, 0x80
        clr r23
        clr r22
        bld r25, 7
        rjmp .Linv_out
.Linv_nan:
        ldi r25, 0x7F
        ldi r24, 0xC0
        clr r23
        clr r22
.Linv_out:
        pop r5
        pop r4
        pop r3
        pop r2
        clr r1
        ret
        .size fh_finv, .-fh_finv

        .section .progmem.fh_finv,"a",@progbits
.Linv_seed:                     /* round(128 / (1/2 + (j + 1/2) / 128)), j = 0..63 */
        .byte 254, 250, 246, 243, 239, 236, 232, 229, 226, 223, 220, 217, 214, 211, 209, 206
        .byte 204, 201, 199, 196, 194, 192, 189, 187, 185, 183, 181, 179, 177, 175, 173, 172
        .byte 170, 168, 166, 165, 163, 161, 160, 158, 157, 155, 154, 152, 151, 150, 148, 147
        .byte 146, 144, 143, 142, 141, 139, 138, 137, 136, 135, 134, 133, 132, 131, 130, 129
