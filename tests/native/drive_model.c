/*
 * Test-only C host of one native model, through fmu_layer.h alone, for valgrind: instantiate,
 * set every input and parameter to its start value (re-deriving in initialisation mode), read
 * every variable, step, save, load a truncated and then the saved state, free. Exit status 0
 * when every call did what it should.
 */
#include <stdio.h>
#include <stdlib.h>

#include "model_info.h"

static int failures;

static void check(int ok, const char *what)
{
    if (!ok) {
        fprintf(stderr, "failed: %s\n", what);
        failures++;
    }
}

static void set_and_get_all(void *model, int set)
{
    size_t i;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        const Variable *v = &MODEL_VARIABLES[i];
        int settable = set && (v->causality == CAUSALITY_INPUT || v->causality == CAUSALITY_PARAMETER);
        double real;
        int whole;
        void *value = v->type == VAR_REAL ? (void *)&real : &whole;
        if (v->type == VAR_STRING) /* no native model has Strings */
            continue;
        check(model_get(model, v->type, &v->vr, 1, value), v->name);
        if (settable)
            check(model_set(model, v->type, &v->vr, 1, value), v->name);
    }
}

int main(void)
{
    void *model = NULL;
    StateBuffer state = {NULL, 0, 0};
    int k;
    check(model_instantiate(NULL, "", &model), "instantiate");
    if (!model)
        return 1;
    check(model_setup_experiment(model, 0.0), "setup experiment");
    check(model_enter_initialization(model), "enter initialisation");
    set_and_get_all(model, 1);
    check(model_exit_initialization(model), "exit initialisation");
    for (k = 0; k < 2100; k++) {
        set_and_get_all(model, 0);
        check(model_do_step(model, k * 1e-3, 1e-3), "step");
    }
    check(model_save_state(model, &state), "save state");
    check(!model_load_state(model, state.data, state.size - 1, 2.1), "refuse a truncated state");
    check(model_load_state(model, state.data, state.size, 2.1), "load state");
    set_and_get_all(model, 0);
    free(state.data);
    model_free(model);
    return failures != 0;
}
