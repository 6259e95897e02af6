/*
 * What a native model offers its FMI layer beyond fmu_layer.h, until fmu_layer.h declares it.
 *
 * model_setup_experiment: the start time of fmi2SetupExperiment. The references' outputs depend
 * on it (the Python twins read it in setup_experiment): PeriodicReference and ShapedReference
 * publish their value at the start time from initialisation on, ContourReference runs its path
 * from it. The layer calls it once, before model_enter_initialization; without the call a model
 * starts at time 0. Returns 1.
 */
#ifndef SERVO_NATIVE_MODEL_H
#define SERVO_NATIVE_MODEL_H

int model_setup_experiment(void *model, double start_time);

#endif
