/*
 * servo-fmu's FMI 3.0 Co-Simulation front: every fmi3* function of an FMU, over the shared layer
 * (layer_core.c) and one model back end (fmu_layer.h), for the native models. It fixes what is FMI
 * 3.0's own:
 *
 *   - the Co-Simulation state machine of FMI 3.0 (its common states and "State Machine for
 *     Co-Simulation") without the optional modes: Instantiated, Initialization Mode, Step Mode,
 *     Terminated. A function called outside the states the standard allows returns fmi3Error naming
 *     the function and the state; any fmi3Error leaves the instance in Terminated ("Super State: FMU
 *     State Settable": getting values, the FMU state functions, fmi3Reset and fmi3FreeInstance are
 *     left), any fmi3Fatal leaves only fmi3FreeInstance; in Instantiated, fmi3Get reads the start
 *     values of inputs and parameters, as the table of that state has it;
 *   - fmi3InstantiateCoSimulation checks the instantiation token and refuses what the FMU cannot
 *     honour (Event Mode, intermediate variables); the Model Exchange and Scheduled Execution
 *     instantiations return NULL with a logged error;
 *   - fmi3EnterInitializationMode takes the experiment (start and stop time), and fmi3DoStep refuses
 *     a step past the stop time, as fmi3EnterInitializationMode's description asks;
 *   - the logger's message is plain text ('#' doubled: FMI 3.0 reads #<valueReference>#), and with
 *     loggingOn = fmi3False or a category switched off nothing reaches the host, errors included;
 *   - every other function of the standard is present and returns fmi3Error naming itself.
 *
 * The standard lets an FMU assume that no fmi3Get follows an fmi3Set in Step Mode without a step in
 * between; these FMUs answer such a get from the inputs just set (a controller's feedthrough output),
 * as their FMI 2.0 twins do.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "layer_core.h"
#include "model_info.h"

#define STEP_MODE STATE_STEP_COMPLETE
#define ANY_LIVE (STATE_INSTANTIATED | STATE_INITIALIZATION_MODE | STEP_MODE | STATE_TERMINATED)
/* Instantiated too: the standard's table of that state reads start values with fmi3Get */
#define GETTABLE (STATE_INSTANTIATED | STATE_INITIALIZATION_MODE | STEP_MODE | STATE_TERMINATED)
#define SETTABLE (STATE_INSTANTIATED | STATE_INITIALIZATION_MODE | STEP_MODE)

#define REQUIRE(inst, function, states)                                  \
    do {                                                                 \
        if ((inst) == NULL) return fmi3Error;                            \
        if (!layer_allowed((inst), (function), (states))) return fmi3Error; \
    } while (0)

static void emit(const Instance *inst, int status, const char *category, const char *text)
{
    size_t length = strlen(text), hashes = 0;
    for (size_t i = 0; i < length; i++) hashes += text[i] == '#';
    char *message = malloc(length + hashes + 1);
    if (message == NULL) return;
    char *out = message;
    for (size_t i = 0; i < length; i++) {
        *out++ = text[i];
        if (text[i] == '#') *out++ = '#';
    }
    *out = '\0';
    ((fmi3LogMessageCallback)inst->logger)(inst->environment, (fmi3Status)status, category, message);
    free(message);
}

static const Flavour FMI3 = {
    {"Instantiated", "Initialization Mode", "Step Mode", NULL, "Terminated", NULL, "fatal"},
    {"Float64", "Int32", "Boolean", "String"},
    "fmi3FreeInstance",
    "fmi3ExitInitializationMode",
    STATE_TERMINATED,
    ANY_LIVE,
    1,
    1,
    emit,
};

/* fmi3Error for a function these FMUs do not provide, naming it and why. */
static fmi3Status unsupported(fmi3Instance instance, const char *function, const char *why)
{
    Instance *inst = instance;
    if (inst == NULL) return fmi3Error;
    if (inst->state == STATE_FATAL) {
        layer_log(inst, fmi3Error, "%s: the instance had a fatal error; only fmi3FreeInstance is allowed", function);
        return fmi3Error;
    }
    return (fmi3Status)layer_fail(inst, fmi3Error, "%s is not supported: %s", function, why);
}

/* ------------------------------------------------------------------------ */
/* Instances                                                                */
/* ------------------------------------------------------------------------ */

const char *fmi3GetVersion(void) { return fmi3Version; }

/* NULL, after logging why, for an interface type the FMU does not have. */
static fmi3Instance refuse_interface(fmi3String instanceName, fmi3Boolean loggingOn,
                                     fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                                     const char *function)
{
    Instance *inst = layer_new_instance(&FMI3, instanceName, (void (*)(void))logMessage, environment, loggingOn);
    if (inst == NULL) return NULL;
    layer_log(inst, fmi3Error, "%s: %s is a Co-Simulation FMU only; use fmi3InstantiateCoSimulation", function,
              MODEL_IDENTIFIER);
    layer_free_instance(inst);
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instantiationToken; (void)resourcePath; (void)visible;
    return refuse_interface(instanceName, loggingOn, instanceEnvironment, logMessage, "fmi3InstantiateModelExchange");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)clockUpdate; (void)lockPreemption;
    (void)unlockPreemption;
    return refuse_interface(instanceName, loggingOn, instanceEnvironment, logMessage,
                            "fmi3InstantiateScheduledExecution");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    /* earlyReturnAllowed only permits an early return, which these FMUs never make */
    (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    Instance *inst = layer_new_instance(&FMI3, instanceName, (void (*)(void))logMessage, instanceEnvironment,
                                        loggingOn);
    if (inst == NULL) return NULL;
    char problem[1024];
    if (instantiationToken == NULL || strcmp(instantiationToken, MODEL_GUID) != 0) {
        layer_log(inst, fmi3Error, "fmi3InstantiateCoSimulation: instantiationToken '%s' is not this FMU's '%s': the "
                  "modelDescription.xml the host read belongs to another build",
                  instantiationToken ? instantiationToken : "(null)", MODEL_GUID);
    } else if (eventModeUsed) {
        layer_log(inst, fmi3Error, "fmi3InstantiateCoSimulation: eventModeUsed is true, but %s has no Event Mode "
                  "(hasEventMode is false); instantiate it with eventModeUsed = false", MODEL_IDENTIFIER);
    } else if (nRequiredIntermediateVariables > 0) {
        layer_log(inst, fmi3Error, "fmi3InstantiateCoSimulation: %zu intermediate variables are required, but %s "
                  "has no Intermediate Update Mode (providesIntermediateUpdate is false)",
                  nRequiredIntermediateVariables, MODEL_IDENTIFIER);
    } else if ((inst->resources = layer_resources_from_path(resourcePath, problem, sizeof problem)) == NULL) {
        layer_log(inst, fmi3Error, "fmi3InstantiateCoSimulation: %s", problem);
    } else if (model_instantiate(inst, inst->resources, &inst->model) > 0) {
        return inst;
    }
    layer_free_instance(inst);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { layer_free_instance(instance); }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3SetDebugLogging", ANY_LIVE);
    if (nCategories > 0 && categories == NULL)
        return (fmi3Status)layer_fail(inst, fmi3Error, "fmi3SetDebugLogging: NULL categories");
    /* as the standard has it: no categories switch all of them; named ones switch just those */
    unsigned int named = nCategories == 0 ? ALL_CATEGORIES : 0;
    for (size_t i = 0; i < nCategories; i++) {
        unsigned int bit = categories[i] ? layer_category_bit(categories[i]) : 0;
        if (bit == 0)
            return (fmi3Status)layer_fail(inst, fmi3Error, "fmi3SetDebugLogging: '%s' is not a log category of %s "
                                          "(logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, "
                                          "logAll)", categories[i] ? categories[i] : "(null)", MODEL_IDENTIFIER);
        named |= bit;
    }
    inst->enabled_categories = loggingOn ? inst->enabled_categories | named : inst->enabled_categories & ~named;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Instance *inst = instance;
    (void)toleranceDefined; (void)tolerance; /* every model steps exactly or at the step: nothing to tolerate */
    REQUIRE(inst, "fmi3EnterInitializationMode", STATE_INSTANTIATED);
    int status = layer_setup_experiment(inst, "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime);
    return (fmi3Status)(status != LAYER_OK ? status : layer_enter_initialization(inst));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3ExitInitializationMode", STATE_INITIALIZATION_MODE);
    return (fmi3Status)layer_exit_initialization(inst, "fmi3ExitInitializationMode"); /* into Step Mode */
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3Terminate", STEP_MODE);
    inst->state = STATE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3Reset", ANY_LIVE);
    return (fmi3Status)layer_reset(inst, "fmi3Reset");
}

/* ------------------------------------------------------------------------ */
/* Getting and setting variables                                            */
/* ------------------------------------------------------------------------ */

/* Every variable is a scalar: one value per value reference. */
static int check_count(Instance *inst, const char *function, size_t nvr, size_t n_values)
{
    if (n_values == nvr) return 1;
    layer_fail(inst, fmi3Error, "%s: nValues = %zu for %zu value references; every variable of %s is a scalar",
               function, n_values, nvr, MODEL_IDENTIFIER);
    return 0;
}

/* What a getter may read in its state: in Instantiated only start values. */
static int check_readable(Instance *inst, const char *function, const fmi3ValueReference vr[], size_t nvr,
                          size_t n_values)
{
    return check_count(inst, function, nvr, n_values)
           && (inst->state != STATE_INSTANTIATED || layer_check_start_values(inst, function, vr, nvr));
}

#define GETTER(function, ctype, var_type)                                                                  \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, ctype values[], \
                        size_t nValues)                                                                    \
    {                                                                                                      \
        Instance *inst = instance;                                                                         \
        REQUIRE(inst, #function, GETTABLE);                                                                \
        if (!check_readable(inst, #function, vr, nvr, nValues)) return fmi3Error;                         \
        return (fmi3Status)layer_get_values(inst, #function, var_type, vr, nvr, values);                   \
    }

#define SETTER(function, ctype, var_type)                                                                        \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const ctype values[], \
                        size_t nValues)                                                                          \
    {                                                                                                            \
        Instance *inst = instance;                                                                               \
        REQUIRE(inst, #function, SETTABLE);                                                                      \
        if (!check_count(inst, #function, nvr, nValues)) return fmi3Error;                                      \
        return (fmi3Status)layer_set_values(inst, #function, var_type, vr, nvr, values);                         \
    }

GETTER(fmi3GetFloat64, fmi3Float64, VAR_REAL)
GETTER(fmi3GetInt32, fmi3Int32, VAR_INTEGER)
GETTER(fmi3GetString, fmi3String, VAR_STRING)
SETTER(fmi3SetFloat64, fmi3Float64, VAR_REAL)
SETTER(fmi3SetInt32, fmi3Int32, VAR_INTEGER)
SETTER(fmi3SetString, fmi3String, VAR_STRING)

/* FMI 3.0 booleans are C bools; the back end's are ints. */
fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3GetBoolean", GETTABLE);
    if (!check_readable(inst, "fmi3GetBoolean", vr, nvr, nValues)) return fmi3Error;
    int *ints = malloc((nvr ? nvr : 1) * sizeof *ints);
    if (ints == NULL) return (fmi3Status)layer_fail(inst, fmi3Error, "fmi3GetBoolean: out of memory");
    int status = layer_get_values(inst, "fmi3GetBoolean", VAR_BOOLEAN, vr, nvr, values != NULL ? ints : NULL);
    for (size_t i = 0; status == LAYER_OK && i < nvr; i++) values[i] = ints[i] != 0;
    free(ints);
    return (fmi3Status)status;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nValues)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3SetBoolean", SETTABLE);
    if (!check_count(inst, "fmi3SetBoolean", nvr, nValues)) return fmi3Error;
    int *ints = malloc((nvr ? nvr : 1) * sizeof *ints);
    if (ints == NULL) return (fmi3Status)layer_fail(inst, fmi3Error, "fmi3SetBoolean: out of memory");
    for (size_t i = 0; values != NULL && i < nvr; i++) ints[i] = values[i];
    int status = layer_set_values(inst, "fmi3SetBoolean", VAR_BOOLEAN, vr, nvr, values != NULL ? ints : NULL);
    free(ints);
    return (fmi3Status)status;
}

#define NO_SUCH_TYPE(function, ctype, qualifier)                                                                   \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, qualifier ctype values[], \
                        size_t nValues)                                                                            \
    {                                                                                                              \
        (void)vr; (void)nvr; (void)values; (void)nValues;                                                          \
        return unsupported(instance, #function, "no variable of this FMU has that type");                         \
    }

NO_SUCH_TYPE(fmi3GetFloat32, fmi3Float32, )
NO_SUCH_TYPE(fmi3GetInt8, fmi3Int8, )
NO_SUCH_TYPE(fmi3GetUInt8, fmi3UInt8, )
NO_SUCH_TYPE(fmi3GetInt16, fmi3Int16, )
NO_SUCH_TYPE(fmi3GetUInt16, fmi3UInt16, )
NO_SUCH_TYPE(fmi3GetUInt32, fmi3UInt32, )
NO_SUCH_TYPE(fmi3GetInt64, fmi3Int64, )
NO_SUCH_TYPE(fmi3GetUInt64, fmi3UInt64, )
NO_SUCH_TYPE(fmi3SetFloat32, fmi3Float32, const)
NO_SUCH_TYPE(fmi3SetInt8, fmi3Int8, const)
NO_SUCH_TYPE(fmi3SetUInt8, fmi3UInt8, const)
NO_SUCH_TYPE(fmi3SetInt16, fmi3Int16, const)
NO_SUCH_TYPE(fmi3SetUInt16, fmi3UInt16, const)
NO_SUCH_TYPE(fmi3SetUInt32, fmi3UInt32, const)
NO_SUCH_TYPE(fmi3SetInt64, fmi3Int64, const)
NO_SUCH_TYPE(fmi3SetUInt64, fmi3UInt64, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetBinary", "no variable of this FMU has that type");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetBinary", "no variable of this FMU has that type");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return unsupported(instance, "fmi3GetClock", "this FMU has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return unsupported(instance, "fmi3SetClock", "this FMU has no clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "the dependencies are in the modelDescription's ModelStructure");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "the dependencies are in the modelDescription's ModelStructure");
}

/* ------------------------------------------------------------------------ */
/* FMU state                                                                */
/* ------------------------------------------------------------------------ */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3GetFMUState", ANY_LIVE);
    return (fmi3Status)layer_get_fmu_state(inst, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3SetFMUState", ANY_LIVE);
    return (fmi3Status)layer_set_fmu_state(inst, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3FreeFMUState", ANY_LIVE);
    layer_free_fmu_state(FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3SerializedFMUStateSize", ANY_LIVE);
    return (fmi3Status)layer_serialized_size(inst, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3SerializeFMUState", ANY_LIVE);
    return (fmi3Status)layer_serialize(inst, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    Instance *inst = instance;
    REQUIRE(inst, "fmi3DeserializeFMUState", ANY_LIVE);
    return (fmi3Status)layer_deserialize(inst, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

/* ------------------------------------------------------------------------ */
/* Co-simulation                                                            */
/* ------------------------------------------------------------------------ */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Instance *inst = instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE(inst, "fmi3DoStep", STEP_MODE);
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL || lastSuccessfulTime == NULL)
        return (fmi3Status)layer_fail(inst, fmi3Error, "fmi3DoStep: NULL pointer for an out-argument "
                                      "(eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime)");
    int status = layer_do_step(inst, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False; /* every step is taken whole, or fails */
    *lastSuccessfulTime = inst->time;
    return (fmi3Status)status;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterStepMode", "there is no Event Mode to leave (hasEventMode is false)");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterEventMode", "this FMU has no Event Mode (hasEventMode is false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives is false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives is false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

/* ------------------------------------------------------------------------ */
/* Clocks, Model Exchange and Scheduled Execution: none here                */
/* ------------------------------------------------------------------------ */

#define NO_CLOCKS "this FMU has no clocks"
#define CO_SIMULATION_ONLY "this FMU is a Co-Simulation FMU only"

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates", "this FMU has no Event Mode");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates", "this FMU has no Event Mode");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterContinuousTimeMode", CO_SIMULATION_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep", CO_SIMULATION_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime", CO_SIMULATION_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", CO_SIMULATION_ONLY);
}
