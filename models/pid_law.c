#include "pid_law.h"

static double derivative(const PIDGains *g, const double state[PID_STATE_SIZE], double error)
{
    return (g->tau * state[PID_DERIVATIVE] + g->kd * (error - state[PID_LAST_ERROR])) / (g->tau + g->h);
}

double pid_output(const PIDGains *g, const double state[PID_STATE_SIZE], double error)
{
    return g->kp * error + g->ki * (state[PID_INTEGRAL] + g->h * error) + derivative(g, state, error);
}

void pid_advance(const PIDGains *g, double state[PID_STATE_SIZE], double error)
{
    state[PID_DERIVATIVE] = derivative(g, state, error);
    state[PID_INTEGRAL] += g->h * error;
    state[PID_LAST_ERROR] = error;
}
