/* The joint-map FMU of an exported SSP: the scenario's path map and inverse kinematics,
 * computed (cosim/experiment/ssp_export.py writes the constants).
 *
 * The generated config.h defines JM_N_PIECES; config.c defines the path (JM_PATH: lines
 * and circular arcs of analytic arc length, JM_LENGTH in total), its orientation
 * (JM_R0 at s = 0, turning at the constant world rate JM_W per unit s), the start pose
 * JM_Q_START and the robot for the closed-form IK (JM_ROBOT, zts_fmu/c/ik_spherical.h).
 */
#ifndef JOINT_MAP_MODEL_H
#define JOINT_MAP_MODEL_H

#include "ik_spherical.h"

enum { JM_LINE = 0, JM_ARC = 1 };

/* One piece of the path: a line a + l u, or an arc c + r (cos(l / r) e1 + sin(l / r) e2),
 * l in [0, length], starting at arc length start. */
typedef struct {
    int kind;
    double a[3], u[3];
    double c[3], r, e1[3], e2[3];
    double length, start;
} jm_piece;

extern const jm_piece JM_PATH[JM_N_PIECES];
extern const double JM_LENGTH;
extern const double JM_R0[9];
extern const double JM_W[3];
extern const double JM_Q_START[IK_NJ];
extern const ik_robot JM_ROBOT;

/* q(0) (the offset of q_ref: exactly 0 at the start), the last solution (the branch and
 * the seed of the next pose) and a failed pose. */
typedef struct {
    double q_zero[IK_NJ];
    double q[IK_NJ];
    double labels[3];
    int have_q;
    int error;      /* an ik_sw_solve code of the last pose that failed, 0: none */
    double error_s; /* its arc length */
} ModelPrivate;

#endif /* JOINT_MAP_MODEL_H */
