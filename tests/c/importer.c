/*
 * A minimal FMI 2.0 co-simulation importer in C for the qcfmu FMUs (used by
 * tests/test_c_importer.py; see docs/non-python-importers.md).
 *
 *   importer CAR_DIR ROAD_DIR STEPS STEP_SIZE [options]
 *
 * CAR_DIR, ROAD_DIR: the extracted QuarterCar.fmu and RoadProfile.fmu.  The
 * program reads each modelDescription.xml (modelIdentifier, guid and the value
 * references it needs), dlopens binaries/linux64/<modelIdentifier>.so, and runs
 * RoadProfile -> QuarterCar like qcfmu's fmpy master: at each communication
 * point the road's z, v, a are set as the car's z_y, v_y, a_y before the car's
 * outputs are read.  It sets C_s (car, Real), profile (road, Integer) and
 * speed (road, Real) to show parameter setting.  One line per communication
 * point on stdout:  t z_h z_b z_s z_u a_h tire_deflection z_y
 *
 * Options:
 *   --C_s VALUE          suspension damping to set (default 1500)
 *   --free road-first    free the road instance first (default: car first)
 *   --no-free            leave both instances alive at exit (no fmi2Terminate/FreeInstance)
 *   --height-only        connect only z -> z_y (v_y, a_y are never set)
 *   --dlclose            dlclose both libraries after freeing the instances
 *   --cycles N           N times in one process: dlopen, instantiate, run, free, dlclose
 *   --profile N          the road's profile code to set (default 1, the bump; 0: leave the
 *                        road FMU's own default, e.g. the measured profile of qcfmu road-fmu)
 *                        (the rows of every cycle go to stdout, one block after another)
 *   --parallel           instantiate the car and the road from two threads at the same
 *                        moment (both wait on a barrier, then call fmi2Instantiate)
 *
 * The program preloads nothing and calls nothing of qcfmu's: the FMU binary (qcfmu's
 * native loader) finds a Python itself ($QCFMU_PYTHON, or python3 on PATH).
 *
 * At the end it says on stderr whether SIGINT still has its default action (the FMUs start
 * Python without its signal handlers).
 *
 * Exit status: 0 success, 1 an FMI call failed, 2 usage or loading error.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- the few FMI 2.0 declarations needed (fmi2FunctionTypes.h) ------------ */
typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef const char* fmi2String;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef unsigned int fmi2ValueReference;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions*, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                                      fmi2Real);
typedef fmi2Status (*Simple)(fmi2Component);
typedef void (*FreeInstance)(fmi2Component);
typedef fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference*, size_t, const fmi2Real*);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference*, size_t, fmi2Real*);
typedef fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference*, size_t,
                                 const fmi2Integer*);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

typedef struct {
    const char* dir;
    char identifier[256];
    char guid[256];
    char path[4096];          /* binaries/linux64/<modelIdentifier>.so */
    char* md;                 /* modelDescription.xml */
    void* lib;
    fmi2Component c;
    Instantiate instantiate;
    SetupExperiment setupExperiment;
    Simple enterInitializationMode, exitInitializationMode, terminate;
    FreeInstance freeInstance;
    SetReal setReal;
    GetReal getReal;
    SetInteger setInteger;
    DoStep doStep;
} Fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] status %d %s: ", instance ? instance : "?", (int)status,
            category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static char* read_file(const char* path) {
    FILE* f = fopen(path, "rb");
    long n;
    char* buf;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc((size_t)n + 1);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) { free(buf); buf = NULL; }
    if (buf) buf[n] = '\0';
    fclose(f);
    return buf;
}

/* Copy attribute `attr` of the element starting at `elem` (before its first '>'). */
static int attribute(const char* elem, const char* attr, char* out, size_t size) {
    char key[64];
    const char *end = strchr(elem, '>'), *p, *q;
    snprintf(key, sizeof key, " %s=\"", attr);
    p = strstr(elem, key);
    if (!p || (end && p > end)) return 0;
    p += strlen(key);
    q = strchr(p, '"');
    if (!q || (size_t)(q - p) >= size) return 0;
    memcpy(out, p, (size_t)(q - p));
    out[q - p] = '\0';
    return 1;
}

/* Value reference of the ScalarVariable called `name`; exits if there is none. */
static fmi2ValueReference vr_of(const Fmu* fmu, const char* name) {
    const char* p = fmu->md;
    char found[256], vr[32];
    while ((p = strstr(p, "<ScalarVariable")) != NULL) {
        if (attribute(p, "name", found, sizeof found) && strcmp(found, name) == 0 &&
            attribute(p, "valueReference", vr, sizeof vr))
            return (fmi2ValueReference)strtoul(vr, NULL, 10);
        p += 15;
    }
    fprintf(stderr, "importer: %s has no variable %s\n", fmu->identifier, name);
    exit(2);
}

static void* symbol(Fmu* fmu, const char* name) {
    void* f = dlsym(fmu->lib, name);
    if (!f) {
        fprintf(stderr, "importer: %s: no symbol %s: %s\n", fmu->identifier, name, dlerror());
        exit(2);
    }
    return f;
}

static void load(Fmu* fmu, const char* dir) {
    char path[4096];
    const char* p;
    fmu->dir = dir;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    fmu->md = read_file(path);
    if (!fmu->md) { fprintf(stderr, "importer: cannot read %s\n", path); exit(2); }
    p = strstr(fmu->md, "<fmiModelDescription");
    if (!p || !attribute(p, "guid", fmu->guid, sizeof fmu->guid)) {
        fprintf(stderr, "importer: %s: no guid\n", path); exit(2);
    }
    p = strstr(fmu->md, "<CoSimulation");
    if (!p || !attribute(p, "modelIdentifier", fmu->identifier, sizeof fmu->identifier)) {
        fprintf(stderr, "importer: %s: no CoSimulation modelIdentifier\n", path); exit(2);
    }
    snprintf(fmu->path, sizeof fmu->path, "%s/binaries/linux64/%s.so", dir, fmu->identifier);
    fmu->lib = dlopen(fmu->path, RTLD_NOW | RTLD_LOCAL);
    if (!fmu->lib) {
        fprintf(stderr, "importer: dlopen %s: %s\n", fmu->path, dlerror());
        exit(2);
    }
    fmu->instantiate = (Instantiate)symbol(fmu, "fmi2Instantiate");
    fmu->setupExperiment = (SetupExperiment)symbol(fmu, "fmi2SetupExperiment");
    fmu->enterInitializationMode = (Simple)symbol(fmu, "fmi2EnterInitializationMode");
    fmu->exitInitializationMode = (Simple)symbol(fmu, "fmi2ExitInitializationMode");
    fmu->terminate = (Simple)symbol(fmu, "fmi2Terminate");
    fmu->freeInstance = (FreeInstance)symbol(fmu, "fmi2FreeInstance");
    fmu->setReal = (SetReal)symbol(fmu, "fmi2SetReal");
    fmu->getReal = (GetReal)symbol(fmu, "fmi2GetReal");
    fmu->setInteger = (SetInteger)symbol(fmu, "fmi2SetInteger");
    fmu->doStep = (DoStep)symbol(fmu, "fmi2DoStep");
}

static void check(fmi2Status s, const Fmu* fmu, const char* call) {
    if (s > fmi2Warning) {
        fprintf(stderr, "importer: %s: %s returned status %d\n", fmu->identifier, call, (int)s);
        exit(1);
    }
}

static void instantiate(Fmu* fmu, const char* name) {
    char uri[4200], real[4096];
    if (!realpath(fmu->dir, real)) { fprintf(stderr, "importer: bad dir %s\n", fmu->dir); exit(2); }
    snprintf(uri, sizeof uri, "file://%s/resources", real);     /* file:///abs/path/resources */
    fmu->c = fmu->instantiate(name, fmi2CoSimulation, fmu->guid, uri, &callbacks, 0, 1);
    if (!fmu->c) { fprintf(stderr, "importer: fmi2Instantiate of %s failed\n", name); exit(1); }
}

static void initialise(Fmu* fmu) {
    check(fmu->setupExperiment(fmu->c, 0, 0.0, 0.0, 0, 0.0), fmu, "fmi2SetupExperiment");
    check(fmu->enterInitializationMode(fmu->c), fmu, "fmi2EnterInitializationMode");
    check(fmu->exitInitializationMode(fmu->c), fmu, "fmi2ExitInitializationMode");
}

typedef struct {
    Fmu* fmu;
    const char* name;
    pthread_barrier_t* barrier;
} Job;

static void* instantiate_after_barrier(void* arg) {
    Job* job = arg;
    pthread_barrier_wait(job->barrier);
    instantiate(job->fmu, job->name);
    return NULL;
}

/* The car and the road instantiated by two threads released together by a barrier. */
static void instantiate_in_parallel(Fmu* car, Fmu* road) {
    pthread_barrier_t barrier;
    pthread_t threads[2];
    Job jobs[2] = {{car, "car", &barrier}, {road, "road", &barrier}};
    int i;
    pthread_barrier_init(&barrier, NULL, 2);
    for (i = 0; i < 2; i++)
        if (pthread_create(&threads[i], NULL, instantiate_after_barrier, &jobs[i]) != 0) {
            fprintf(stderr, "importer: pthread_create failed\n");
            exit(2);
        }
    for (i = 0; i < 2; i++) pthread_join(threads[i], NULL);
    pthread_barrier_destroy(&barrier);
}

typedef struct {
    int steps, road_first, no_free, height_only, do_dlclose, parallel, profile;
    double h, C_s;
} Options;

static void run(const char* car_dir, const char* road_dir, const Options* o) {
    Fmu car = {0}, road = {0};
    int k, i, n_in;
    fmi2ValueReference road_out[3], car_in[3], car_out[7], vr;
    fmi2Real values[7];
    fmi2Integer profile = o->profile;
    static const char* out_names[] = {"z_h", "z_b", "z_s", "z_u", "a_h", "tire_deflection", "z_y"};

    load(&car, car_dir);
    load(&road, road_dir);
    for (i = 0; i < 3; i++) {
        road_out[i] = vr_of(&road, (const char*[]){"z", "v", "a"}[i]);
        car_in[i] = vr_of(&car, (const char*[]){"z_y", "v_y", "a_y"}[i]);
    }
    for (i = 0; i < 7; i++) car_out[i] = vr_of(&car, out_names[i]);
    n_in = o->height_only ? 1 : 3;

    if (o->parallel) {
        instantiate_in_parallel(&car, &road);
    } else {
        instantiate(&car, "car");
        instantiate(&road, "road");
    }
    vr = vr_of(&car, "C_s");
    check(car.setReal(car.c, &vr, 1, &o->C_s), &car, "fmi2SetReal(C_s)");
    if (profile != 0) { /* 0: the road FMU's own default profile */
        vr = vr_of(&road, "profile");
        check(road.setInteger(road.c, &vr, 1, &profile), &road, "fmi2SetInteger(profile)");
    }
    vr = vr_of(&road, "speed");
    values[0] = 10.0 / 3.6;
    check(road.setReal(road.c, &vr, 1, values), &road, "fmi2SetReal(speed)");
    initialise(&car);
    initialise(&road);

    for (k = 0; k <= o->steps; k++) {
        double t = k * o->h;
        check(road.getReal(road.c, road_out, 3, values), &road, "fmi2GetReal");
        check(car.setReal(car.c, car_in, (size_t)n_in, values), &car, "fmi2SetReal");
        check(car.getReal(car.c, car_out, 7, values), &car, "fmi2GetReal");
        printf("%.17g", t);
        for (i = 0; i < 7; i++) printf(" %.17g", values[i]);
        printf("\n");
        if (k == o->steps) break;
        check(car.doStep(car.c, t, o->h, 1), &car, "fmi2DoStep");
        check(road.doStep(road.c, t, o->h, 1), &road, "fmi2DoStep");
    }
    if (o->no_free) {
        fprintf(stderr, "importer: instances left alive\n");
    } else {
        check(car.terminate(car.c), &car, "fmi2Terminate");
        check(road.terminate(road.c), &road, "fmi2Terminate");
        if (o->road_first) {
            road.freeInstance(road.c);
            car.freeInstance(car.c);
        } else {
            car.freeInstance(car.c);
            road.freeInstance(road.c);
        }
    }
    if (o->do_dlclose) {
        if (dlclose(road.lib) != 0) fprintf(stderr, "importer: dlclose road: %s\n", dlerror());
        if (dlclose(car.lib) != 0) fprintf(stderr, "importer: dlclose car: %s\n", dlerror());
        fprintf(stderr, "importer: after dlclose: road %s, car %s\n",
                dlopen(road.path, RTLD_NOW | RTLD_NOLOAD) ? "still loaded" : "unloaded",
                dlopen(car.path, RTLD_NOW | RTLD_NOLOAD) ? "still loaded" : "unloaded");
    }
    free(car.md);
    free(road.md);
}

int main(int argc, char** argv) {
    Options o = {0, 0, 0, 0, 0, 0, 1, 0.0, 1500.0};
    int i, cycles = 1;

    if (argc < 5) {
        fprintf(stderr, "usage: %s CAR_DIR ROAD_DIR STEPS STEP_SIZE [--C_s V] [--free road-first] "
                        "[--no-free] [--height-only] [--dlclose] [--cycles N] [--parallel] "
                        "[--profile N]\n", argv[0]);
        return 2;
    }
    o.steps = atoi(argv[3]);
    o.h = atof(argv[4]);
    for (i = 5; i < argc; i++) {
        if (strcmp(argv[i], "--C_s") == 0 && i + 1 < argc) o.C_s = atof(argv[++i]);
        else if (strcmp(argv[i], "--free") == 0 && i + 1 < argc) o.road_first = !strcmp(argv[++i], "road-first");
        else if (strcmp(argv[i], "--no-free") == 0) o.no_free = 1;
        else if (strcmp(argv[i], "--height-only") == 0) o.height_only = 1;
        else if (strcmp(argv[i], "--dlclose") == 0) o.do_dlclose = 1;
        else if (strcmp(argv[i], "--parallel") == 0) o.parallel = 1;
        else if (strcmp(argv[i], "--cycles") == 0 && i + 1 < argc) cycles = atoi(argv[++i]);
        else if (strcmp(argv[i], "--profile") == 0 && i + 1 < argc) o.profile = atoi(argv[++i]);
        else { fprintf(stderr, "importer: unknown option %s\n", argv[i]); return 2; }
    }
    if (o.steps < 1 || !(o.h > 0) || cycles < 1) {
        fprintf(stderr, "importer: STEPS >= 1, STEP_SIZE > 0, --cycles >= 1\n");
        return 2;
    }
    if (cycles > 1) {
        if (o.no_free) { fprintf(stderr, "importer: --cycles needs the instances freed\n"); return 2; }
        o.do_dlclose = 1;
    }
    for (i = 0; i < cycles; i++) {
        run(argv[1], argv[2], &o);
        if (cycles > 1) fprintf(stderr, "importer: cycle %d done\n", i + 1);
    }
    fflush(stdout);
    {
        struct sigaction action;
        sigaction(SIGINT, NULL, &action);
        fprintf(stderr, "importer: SIGINT action %s\n",
                action.sa_handler == SIG_DFL ? "default" : "changed");
    }
    fprintf(stderr, "importer: done\n");
    return 0;
}
