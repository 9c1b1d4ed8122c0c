/* Closed-form inverse kinematics of a 6R arm with a spherical wrist, in C99 beside the core.
 *
 * The twin of zts_fmu/motion/spherical_wrist.py (SphericalWristIk.solve_one, the float
 * path): the same constants (computed by that module from the robot's chain, copied into
 * ik_robot), the same eight candidates (shoulder, elbow and wrist labels), the same rule:
 * the last call's branch if its solution lies within IK_JUMP_RAD of the seed in every
 * joint, else the branch nearest the seed (each angle moved by whole turns to the one
 * nearest the seed's). The tests hold the two to 1e-13 rad.
 *
 * Beside it the chain's forward kinematics and frame Jacobian (world-aligned at the frame,
 * rows (v; w)) and a 6 x 6 solve, so a joint map computes q(S) and q' = J^-1 twist. No
 * heap, no global state: an ik_robot is plain data.
 */
#ifndef IK_SPHERICAL_H
#define IK_SPHERICAL_H

#define IK_NJ 6
#define IK_JUMP_RAD 0.25
#define IK_SINGULAR_TOL 1e-9
#define IK_REACH_RTOL 1e-12

enum { IK_OK = 0, IK_OUT_OF_REACH = 1, IK_SHOULDER_SINGULAR = 2, IK_WRIST_SINGULAR = 3 };

/* The chain: joint i's placement in its parent (rotation row major, translation), its axis
 * in its own frame (unit); the frame's placement on the last joint. */
typedef struct {
    double P[IK_NJ][9];
    double t[IK_NJ][3];
    double e[IK_NJ][3];
    double Pf[9];
    double tf[3];
} ik_chain;

/* The closed form's constants (zts_fmu.motion.spherical_wrist._Constants, same names). M is
 * the 3 x 7 matrix whose columns the pose's vectors are dotted with (row major);
 * pose_vectors the 3 x 3 matrix of the frame's constant vectors (row major). */
typedef struct {
    double M[21];
    double a1e[3], o12[2], c0n, u[2], w[2], uu, ww, rho3, phi3, s3;
    double A4[3], A5[3], K[3], cos45, den45, kk, a56, k1, k2, a46, k6, ref6[3], ref6x[3];
    double pose_vectors[9];
    double o1[3];
    double scale;
} ik_constants;

typedef struct {
    ik_chain chain;
    ik_constants k;
} ik_robot;

/* Joint positions q of the frame pose (p, R row major), from seed; labels (three +-1: the
 * shoulder, elbow and wrist branch) are the last call's on entry and this one's on return.
 * Returns IK_OK, or why there is no solution (q then unchanged). */
int ik_sw_solve(const ik_robot *r, const double p[3], const double R[9],
                const double seed[IK_NJ], double labels[3], double q[IK_NJ]);

/* The frame's position p and rotation R (row major) at q. */
void ik_chain_pose(const ik_chain *c, const double q[IK_NJ], double p[3], double R[9]);

/* The frame Jacobian at q, world-aligned at the frame origin, row major 6 x 6. */
void ik_chain_jacobian(const ik_chain *c, const double q[IK_NJ], double J[36]);

/* x = A^-1 b for a 6 x 6 A (row major), Gaussian elimination with partial pivoting; A and b
 * are overwritten. Returns 0, or -1 when A is singular. */
int ik_solve6(double A[36], double b[6], double x[6]);

#endif /* IK_SPHERICAL_H */
