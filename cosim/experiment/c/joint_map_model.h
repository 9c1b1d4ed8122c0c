/* The joint-map FMU of an exported SSP: the scenario's path map and inverse kinematics as
 * a table over the arc length s in [0, 1] (cosim/engine/ssp.py builds it).
 *
 * The generated config.h defines JM_N (samples), JM_NQ (joints) and the constant tables
 * JM_Q (q(s_k) - q_start, row k of JM_NQ) and JM_DQ (dq/ds at s_k), s_k = k / (JM_N - 1).
 */
#ifndef JOINT_MAP_MODEL_H
#define JOINT_MAP_MODEL_H

typedef struct {
    int unused; /* no state: the outputs follow the inputs */
} ModelPrivate;

#endif /* JOINT_MAP_MODEL_H */
