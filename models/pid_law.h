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

#include "fmu_layer.h"
#include "native_math.h"

typedef struct {
    double kp, ki, kd, tau, h; /* V/mm, V/(mm s), V s/mm, s, s */
    double integral;           /* I_(k-1), mm s */
    double derivative;         /* D_(k-1), V */
    double last_error;         /* e_(k-1), mm */
} PIDLaw;

/* A law of these gains at the zero state. */
void pid_init(PIDLaw *law, double kp, double ki, double kd, double tau, double h);

/* The PID term at sample k from e_k (V); no state change. */
double pid_output(const PIDLaw *law, double error);

/* Move from sample k to k+1 given e_k. */
void pid_advance(PIDLaw *law, double error);

/* The step check of pid_law.check_step: 1 when step_size is the sample time the law is
 * discretised at, else 0 with the Python model's message logged. */
int pid_check_step(const Instance *instance, double step_size, double sample_time);

/* The state (integral, derivative, last error) as three doubles, and back. */
int pid_save(const PIDLaw *law, StateBuffer *buffer);
void pid_load(PIDLaw *law, StateReader *reader);

#endif
