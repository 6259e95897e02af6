/*
 * The backward-Euler PID law shared by pid_controller.c and cross_coupled_controller.c, the C
 * twin of pid_law.py (pid_controller.py says why backward Euler):
 *
 *     I_k = I_(k-1) + h e_k
 *     D_k = (tau D_(k-1) + Kd (e_k - e_(k-1))) / (tau + h)
 *     PID_k = Kp e_k + Ki I_k + D_k
 */
#ifndef SERVO_PID_LAW_H
#define SERVO_PID_LAW_H

typedef struct {
    double kp, ki, kd, tau, h; /* V/mm, V/(mm s), V s/mm, s, s */
} PIDGains;

/* A law's state, as the models declare it (pid_law.PIDLaw.state): I_(k-1) (mm s), D_(k-1) (V),
 * e_(k-1) (mm). */
enum { PID_INTEGRAL, PID_DERIVATIVE, PID_LAST_ERROR, PID_STATE_SIZE };

/* The PID term at sample k from e_k (V); no state change. */
double pid_output(const PIDGains *gains, const double state[PID_STATE_SIZE], double error);

/* Move from sample k to k+1 given e_k. */
void pid_advance(const PIDGains *gains, double state[PID_STATE_SIZE], double error);

#endif
