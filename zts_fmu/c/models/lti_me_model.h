/* The continuous linear plant as a Model Exchange FMU: x' = A x + B u, y = C x + D u.
 *
 * The generated config.h defines LTI_NX, LTI_NU, LTI_NY, the row-major constant matrices
 * LTI_A, LTI_B, LTI_C, LTI_D and the physical ranges LTI_U_MAX, LTI_Y_MAX before
 * including this header. The state is the FMI variable x (ModelVars.xs), its derivative
 * der_x (ModelVars.dxs); the importer integrates it.
 */
#ifndef LTI_ME_MODEL_H
#define LTI_ME_MODEL_H

typedef struct {
    int unused; /* the whole state is in the FMI variables */
} ModelPrivate;

#endif /* LTI_ME_MODEL_H */
