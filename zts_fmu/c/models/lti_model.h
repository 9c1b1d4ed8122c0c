/* The discrete linear plant FMU: x[n+1] = Ad x[n] + Bd u[n], y[n] = Cd x[n] + Dd u[n].
 *
 * The generated config.h defines LTI_NX, LTI_NU, LTI_NY and the row-major constant
 * matrices LTI_AD, LTI_BD, LTI_CD, LTI_DD before including this header.
 */
#ifndef LTI_MODEL_H
#define LTI_MODEL_H

/* C99 has no zero-length arrays: a plant without states keeps one unused slot. */
#define LTI_NX_ALLOC (LTI_NX > 0 ? LTI_NX : 1)

typedef struct {
    double x[LTI_NX_ALLOC];  /* state x[n] */
    double xn[LTI_NX_ALLOC]; /* scratch for x[n+1], so the update reads the old state only */
} ModelPrivate;

#endif /* LTI_MODEL_H */
