/* The 6-axis flexible-joint robot's step in C: Spong's model, motor-side servos, RK4.
 *
 * The compiled twin of modelica_like_models/flexible_robot.py (FlexibleJointRobot, the
 * reference implementation; the tests hold the two to 1e-12 over the reference move and a
 * random excitation). State x = (q, q', theta, theta', xi), 30 numbers; inputs q_ref,
 * v_ff, a_ff held over a step (zero-order hold):
 *
 *     q''      = ABA(q, q', tau_j),           tau_j = K (theta - q) + D (theta' - q')
 *     theta''  = (kv e_w + ki xi + tau_ff - tau_j) / B,   e_w = kp (theta_d - theta) + v - theta'
 *     xi'      = e_w
 *
 * with theta_d = q_ref + K^-1 g(q_ref), v = v_ff (with velocity feedforward) and tau_ff the
 * rigid-body inverse dynamics at the reference plus B a_ff (or g(q_ref) only). The rigid
 * body algorithms are the articulated-body algorithm (ABA) and the recursive Newton-Euler
 * algorithm (RNEA) of a serial chain of revolute joints, in world coordinates (as pinocchio
 * computes them), on the numbers of the same pinocchio model: joint placements, axes and
 * body inertias are copied from it at construction (fr_model), nothing is typed twice.
 *
 * No heap: an fr_robot is one fixed-size struct; fr_init checks the parameters once and
 * fr_step never fails (it reports a non-finite state with its return value).
 */
#ifndef FLEXIBLE_ROBOT_H
#define FLEXIBLE_ROBOT_H

#include <stddef.h>

#define FR_NJ 6            /* joints */
#define FR_NX (5 * FR_NJ)  /* state size */
#define FR_MESSAGE_SIZE 256

enum { FR_OK = 0, FR_BAD_PARAMETER = 1, FR_NOT_FINITE = 2 };
enum { FR_TORQUE_FF_INVERSE_DYNAMICS = 0, FR_TORQUE_FF_GRAVITY = 1 };

/* The rigid chain: joint i's placement in its parent (rotation row major, translation),
 * its axis in its own frame (unit), its body's mass, centre of mass and rotational inertia
 * about the centre of mass (row major, joint frame); the frame placement on the last
 * joint; gravity [m/s^2]. */
typedef struct {
    double P[FR_NJ][9];
    double t[FR_NJ][3];
    double e[FR_NJ][3];
    double mass[FR_NJ];
    double com[FR_NJ][3];
    double Ic[FR_NJ][9];
    double Pf[9];
    double tf[3];
    double gravity[3];
} fr_model;

/* The plant: the chain, joint springs and servos (link units), the step.
 * K, D: joint stiffness and damping; B: motor inertia; kp, kv: position and velocity
 * gains; ki = kv / Ti: velocity integral gain. a_th, a_thd, a_q, a_qd, a_xi: the motor
 * acceleration's coefficients on theta, theta', q, q', xi (as the Python model forms them,
 * (kv (-kp) - K) / B etc., passed in so both round alike). */
typedef struct {
    fr_model m;
    double K[FR_NJ], D[FR_NJ], B[FR_NJ], kp[FR_NJ], kv[FR_NJ];
    double a_th[FR_NJ], a_thd[FR_NJ], a_q[FR_NJ], a_qd[FR_NJ], a_xi[FR_NJ];
    double h;
    int substeps;
    int torque_ff;
    int velocity_ff;
} fr_params;

typedef struct {
    fr_params p;
    double x[FR_NX];
    double c[FR_NX];       /* setpoint terms of x' (theta'' and xi' rows) */
    double held[3 * FR_NJ]; /* the inputs c was computed for */
    int have_held;
    double pose[7];        /* frame position, quaternion (x, y, z, w) */
} fr_robot;

int fr_init(fr_robot *r, const fr_params *p, char *msg, size_t size);
/* At rest in static equilibrium at q: theta = q + K^-1 g(q), integrators 0. */
void fr_reset(fr_robot *r, const double q[FR_NJ]);
/* One step of h with the inputs held; FR_OK or FR_NOT_FINITE. The outputs (the state's
 * views in Python and pose) are valid after it. */
int fr_step(fr_robot *r, const double q_ref[FR_NJ], const double v_ff[FR_NJ],
            const double a_ff[FR_NJ]);
size_t fr_robot_sizeof(void);

/* The rigid-body algorithms on their own (tests compare them with pinocchio's). */
void fr_aba(const fr_model *m, const double q[FR_NJ], const double v[FR_NJ],
            const double tau[FR_NJ], double qdd[FR_NJ]);
void fr_rnea(const fr_model *m, const double q[FR_NJ], const double v[FR_NJ],
             const double a[FR_NJ], double tau[FR_NJ]);
void fr_frame_pose(const fr_model *m, const double q[FR_NJ], double pose[7]);
/* RNEA of n rows (each n x 6, row major) into tau (n x 6). */
void fr_rnea_rows(const fr_model *m, const double *q, const double *v, const double *a, long n,
                  double *tau);
/* Frame positions of n joint rows q (n x 6) into out (n x 3). */
void fr_frame_positions(const fr_model *m, const double *q, long n, double *out);

#endif /* FLEXIBLE_ROBOT_H */
