/* The int32 fixed-point routines of benchmarks/fixed_point.py's probe (not part of the library):
 * fh_qmul(a, b) about a b / 2^32 from the top three bytes of each (the 24 x 24-bit product of fh_mul24.inc
 * with the signs corrected), fh_q2f(q, F) = q 2^-F as a float (truncated), fh_f2q(x, F) = trunc(x 2^F)
 * (|x| 2^F < 2^31). avr-gcc ABI: a or x in r25:r22, b in r21:r18 or F in r20, the result in r25:r22. */
#include "fh_mul24.inc"

        /* r25:r22 = -r25:r22 (two's complement) */
        .macro NEG32
        com r25
        com r24
        com r23
        neg r22
        sbci r23, 0xFF
        sbci r24, 0xFF
        sbci r25, 0xFF
        .endm
        .section .text.fh_qmul,"ax",@progbits
        .global fh_qmul
        .type fh_qmul, @function
; int32 fh_qmul(int32 a, int32 b): about (a b) / 2^32 from the top three bytes of each
fh_qmul:
        mov r18, r21
        clr r22
        MUL24HI r22, r23, r24, r25, r19, r20, r18
        sbrs r25, 7
        rjmp 1f
        sub r27, r19
        sbc r30, r20
        sbc r31, r18
1:      sbrs r18, 7
        rjmp 2f
        sub r27, r23
        sbc r30, r24
        sbc r31, r25
2:      movw r22, r26
        movw r24, r30
        clr r1
        ret
        .size fh_qmul, .-fh_qmul

; float fh_q2f(int32 q, int8 F): q 2^-F (truncated)
        .section .text.fh_q2f,"ax",@progbits
        .global fh_q2f
        .type fh_q2f, @function
fh_q2f:
        mov r0, r25             ; sign
        sbrs r25, 7
        rjmp 1f
        NEG32
1:      mov r18, r22
        or r18, r23
        or r18, r24
        or r18, r25
        brne 11f
        ret                     ; zero
11:     ldi r21, 158
        sub r21, r20            ; E = 158 - F - s
2:      tst r25
        brne 3f
        mov r25, r24            ; normalise by a byte
        mov r24, r23
        mov r23, r22
        clr r22
        subi r21, 8
        rjmp 2b
3:      sbrc r25, 7
        rjmp 4f
        lsl r22
        rol r23
        rol r24
        rol r25
        dec r21
        rjmp 3b
4:      ; mantissa r25:r24:r23 (hidden bit in r25 bit 7), exponent r21
        mov r22, r23
        mov r23, r24
        mov r24, r25
        lsl r24                 ; drop hidden bit
        lsr r21
        ror r24
        mov r25, r21
        sbrc r0, 7
        ori r25, 0x80
        ret
        .size fh_q2f, .-fh_q2f

; int32 fh_f2q(float x, int8 F): trunc(x 2^F) (|x| 2^F < 2^31)
        .section .text.fh_f2q,"ax",@progbits
        .global fh_f2q
        .type fh_f2q, @function
fh_f2q:
        mov r0, r25             ; sign
        lsl r24
        rol r25                 ; r25 = E
        tst r25
        breq 9f
        sec
        ror r24                 ; hidden bit
        ; k = E - 150 + F
        mov r21, r25
        subi r21, 150
        add r21, r20
        clr r25
        ; M in r24:r23:r22 (r25 = 0); shift by k
        tst r21
        brmi 5f
        breq 7f
4:      lsl r22
        rol r23
        rol r24
        rol r25
        dec r21
        brne 4b
        rjmp 7f
5:      cpi r21, -24
        brlt 9f
6:      cpi r21, -8
        brge 61f
        mov r22, r23
        mov r23, r24
        clr r24
        subi r21, -8
        rjmp 6b
61:     tst r21
        breq 7f
62:     lsr r24
        ror r23
        ror r22
        inc r21
        brne 62b
7:      sbrs r0, 7
        ret
        NEG32
        ret
9:      clr r22
        clr r23
        clr r24
        clr r25
        ret
        .size fh_f2q, .-fh_f2q
