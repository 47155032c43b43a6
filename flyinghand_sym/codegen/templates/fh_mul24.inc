/* MUL24HI z, x0, x1, x2, y0, y1, y2: the 24 x 24-bit unsigned product x y less x0 y0, in bytes of
 * weight 2^8 (r21), 2^16 (r26), 2^24 (r27), 2^32 (r30) and 2^40 (r31): r31:r30:r27 = floor(x y / 2^24)
 * but for the dropped x0 y0 < 2^16, r26 the byte below. \z is a register holding zero; clobbers r0, r1.
 * Shared by fh_sincos.S and fh_finv.S. */
        .macro MUL24HI z, x0, x1, x2, y0, y1, y2
        mul \x1, \y0            ; weight 2^8
        mov r21, r0
        mov r26, r1
        clr r27
        mul \x0, \y1
        add r21, r0
        adc r26, r1
        adc r27, \z
        clr r30                 ; weight 2^16
        mul \x2, \y0
        add r26, r0
        adc r27, r1
        adc r30, \z
        mul \x1, \y1
        add r26, r0
        adc r27, r1
        adc r30, \z
        mul \x0, \y2
        add r26, r0
        adc r27, r1
        adc r30, \z
        clr r31                 ; weight 2^24
        mul \x2, \y1
        add r27, r0
        adc r30, r1
        adc r31, \z
        mul \x1, \y2
        add r27, r0
        adc r30, r1
        adc r31, \z
        mul \x2, \y2            ; weight 2^32
        add r30, r0
        adc r31, r1
        .endm
