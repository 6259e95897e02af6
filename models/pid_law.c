#include "pid_law.h"

#include <math.h>

void pid_init(PIDLaw *law, double kp, double ki, double kd, double tau, double h)
{
    law->kp = kp;
    law->ki = ki;
    law->kd = kd;
    law->tau = tau;
    law->h = h;
    law->integral = law->derivative = law->last_error = 0.0;
}

static double derivative(const PIDLaw *law, double error)
{
    return (law->tau * law->derivative + law->kd * (error - law->last_error)) / (law->tau + law->h);
}

double pid_output(const PIDLaw *law, double error)
{
    return law->kp * error + law->ki * (law->integral + law->h * error) + derivative(law, error);
}

void pid_advance(PIDLaw *law, double error)
{
    law->derivative = derivative(law, error);
    law->integral += law->h * error;
    law->last_error = error;
}

int pid_check_step(const Instance *instance, double step_size, double sample_time)
{
    if (fabs(step_size - sample_time) > 1e-9 * sample_time) {
        layer_log(instance, 3, "communication step %g s differs from sample_time = %g s, the step "
                  "the controller is discretised at; set sample_time to the communication step",
                  step_size, sample_time);
        return 0;
    }
    return 1;
}

int pid_save(const PIDLaw *law, StateBuffer *buffer)
{
    return state_put_double(buffer, law->integral) && state_put_double(buffer, law->derivative)
        && state_put_double(buffer, law->last_error);
}

void pid_load(PIDLaw *law, StateReader *reader)
{
    law->integral = state_get_double(reader);
    law->derivative = state_get_double(reader);
    law->last_error = state_get_double(reader);
}
