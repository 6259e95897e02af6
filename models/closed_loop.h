/*
 * A paper's closed loop as one native FMU: what the loop back end (closed_loop.c) and the header
 * generated for one loop (loop_info.h, fmi_export.native.loop_info_header) agree on.
 *
 * Every component model's C twin is compiled into the loop's binary as its own translation unit
 * (component_<Model>.c, generated), with its own model_info.h and its model_* functions renamed
 * <Model>_model_*; the loop calls them through a ComponentModel table. A model used twice (the x
 * and y axes) is compiled once and instantiated twice.
 */
#ifndef SERVO_CLOSED_LOOP_H
#define SERVO_CLOSED_LOOP_H

#include "fmu_layer.h"

/* One component model's back end, as fmu_layer.h declares it, renamed <Model>_model_*. */
typedef struct {
    const char *identifier;
    int (*instantiate)(Instance *instance, const char *resources, void **model);
    void (*free_model)(void *model);
    int (*setup_experiment)(void *model, double start_time);
    int (*enter_initialization)(void *model);
    int (*exit_initialization)(void *model);
    int (*get)(void *model, VariableType type, const unsigned int vr[], size_t nvr, void *values);
    int (*set)(void *model, VariableType type, const unsigned int vr[], size_t nvr, const void *values);
    int (*do_step)(void *model, double time, double h);
    int (*save_state)(void *model, StateBuffer *buffer);
    int (*load_state)(void *model, const unsigned char *data, size_t size, double time);
} ComponentModel;

/* The prototypes of a model's renamed back end, and its table. */
#define LOOP_DECLARE_COMPONENT_MODEL(prefix)                                                         \
    int prefix##_model_instantiate(Instance *instance, const char *resources, void **model);         \
    void prefix##_model_free(void *model);                                                           \
    int prefix##_model_setup_experiment(void *model, double start_time);                             \
    int prefix##_model_enter_initialization(void *model);                                            \
    int prefix##_model_exit_initialization(void *model);                                             \
    int prefix##_model_get(void *model, VariableType type, const unsigned int vr[], size_t nvr, void *values); \
    int prefix##_model_set(void *model, VariableType type, const unsigned int vr[], size_t nvr,      \
                           const void *values);                                                      \
    int prefix##_model_do_step(void *model, double time, double h);                                  \
    int prefix##_model_save_state(void *model, StateBuffer *buffer);                                 \
    int prefix##_model_load_state(void *model, const unsigned char *data, size_t size, double time);

#define LOOP_COMPONENT_MODEL(prefix)                                                                 \
    {#prefix, prefix##_model_instantiate, prefix##_model_free, prefix##_model_setup_experiment,      \
     prefix##_model_enter_initialization, prefix##_model_exit_initialization, prefix##_model_get,   \
     prefix##_model_set, prefix##_model_do_step, prefix##_model_save_state, prefix##_model_load_state}

typedef struct {
    const char *name; /* the System's component name: "ctrl" */
    const ComponentModel *model;
} LoopComponent;

/* One connection, a Real output into a Real input. target is the input as its component declares
 * it (its value reference in that component, "component.input" as its name, its range): the
 * loop refuses what that component's FMU would refuse from the ordered master. */
typedef struct {
    int source;
    unsigned int source_vr;
    const char *source_name;
    int target;
    Variable target_variable;
} LoopLink;

/* A Real output of the loop: a component's output, read after every propagation. */
typedef struct {
    unsigned int vr;
    int component;
    unsigned int component_vr;
} LoopOutput;

/* A parameter of the loop, "component.name": the loop keeps its value (an Integer or Boolean as a
 * double, exact) and sets it into the component each time the components are made. */
typedef struct {
    unsigned int vr;
    VariableType type;
    int component;
    unsigned int component_vr;
    double start;
} LoopParameter;

#endif
