#define _GNU_SOURCE
/* A fake OpenHaptics HD library for the tests of the `openhaptics` backend: the functions
 * it calls, with the signatures and constants of HD/hd.h and HD/hdDefines.h, over a
 * simulated joint 1 (inertia M, viscous VV, pushed by a "hand" torque HAND·sin(2π·0.5·t)).
 * hdStartScheduler starts a thread that calls the scheduled callback at 1 kHz (absolute
 * sleeps on CLOCK_MONOTONIC) for at most TICKS ticks or until it returns
 * HD_CALLBACK_DONE. Each servo tick's joint angle read and torque set is recorded, and
 * written to LOG_PATH by hdDisableDevice: one line "q torque_mNm" per tick, then
 * "end ticks=N enabled=E disabled=1 frames_open=F". Built by the test with
 * cc -shared -fPIC -DLOG_PATH='"..."' [-DERROR_AT=k -DERROR_CODE=c] [-DINIT_FAIL=1]. */
#include <pthread.h>
#include <stdio.h>
#include <math.h>
#include <time.h>

#ifndef TICKS
#define TICKS 5000
#endif
#ifndef ERROR_AT
#define ERROR_AT -1
#endif
#ifndef ERROR_CODE
#define ERROR_CODE 0x0302 /* HD_COMM_ERROR */
#endif
#ifndef INIT_FAIL
#define INIT_FAIL 0
#endif
#ifndef M
#define M 5e-3
#endif
#ifndef VV
#define VV 2e-3
#endif
#ifndef HAND
#define HAND 4e-3
#endif
#ifndef LOG_PATH
#define LOG_PATH "fake_hd.log"
#endif

typedef unsigned int HHD;
typedef unsigned int HDenum;
typedef unsigned int HDerror;
typedef unsigned int HDCallbackCode;
typedef unsigned long HDSchedulerHandle;
typedef HDCallbackCode (*HDSchedulerCallback)(void *);
typedef struct {
    HDerror errorCode;
    int internalErrorCode;
    HHD hHD;
} HDErrorInfo;

static HDSchedulerCallback g_cb;
static void *g_data;
static pthread_t g_thread;
static volatile int g_run;
static int g_started, g_enabled, g_frames_open, g_ticks;
static HDerror g_pending;
static double g_q, g_qd, g_tau;
static double g_log_q[TICKS], g_log_tau[TICKS];

HHD hdInitDevice(const char *name) {
    (void)name;
    if (INIT_FAIL) {
        g_pending = 0x0300; /* HD_DEVICE_FAULT */
        return 0xFFFFFFFFu; /* HD_INVALID_HANDLE */
    }
    return 0;
}

void hdEnable(HDenum cap) {
    if (cap == 0x4000) g_enabled = 1; /* HD_FORCE_OUTPUT */
}

void hdBeginFrame(HHD h) { (void)h; g_frames_open++; }

void hdEndFrame(HHD h) {
    (void)h;
    g_frames_open--;
    /* The joint over one tick, at the torque set (mN·m) and the hand's. */
    double t = g_ticks * 1e-3;
    double u = g_tau * 1e-3 + HAND * sin(2.0 * M_PI * 0.5 * t);
    for (int i = 0; i < 10; i++) {
        g_qd += 1e-4 * (u - VV * g_qd) / M;
        g_q += 1e-4 * g_qd;
    }
}

void hdGetDoublev(HDenum what, double *v) {
    if (what == 0x2100) { /* HD_CURRENT_JOINT_ANGLES */
        v[0] = g_q;
        v[1] = 0.1;
        v[2] = 0.2;
        if (g_ticks < TICKS) g_log_q[g_ticks] = g_q;
    }
}

void hdSetDoublev(HDenum what, const double *v) {
    if (what == 0x2703) { /* HD_CURRENT_JOINT_TORQUE */
        g_tau = v[0];
        if (g_ticks < TICKS) g_log_tau[g_ticks] = v[0];
    }
}

HDErrorInfo hdGetError(void) {
    HDErrorInfo e = {g_pending, g_pending ? -7 : 0, 0};
    g_pending = 0;
    return e;
}

static void *scheduler(void *arg) {
    (void)arg;
    struct timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    while (g_run && g_ticks < TICKS) {
        next.tv_nsec += 1000000;
        if (next.tv_nsec >= 1000000000) {
            next.tv_nsec -= 1000000000;
            next.tv_sec++;
        }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
        HDSchedulerCallback cb = g_cb;
        if (!cb) continue;
        if (g_ticks == ERROR_AT) g_pending = ERROR_CODE;
        if (cb(g_data) == 0) g_cb = 0; /* HD_CALLBACK_DONE */
        g_ticks++;
    }
    return NULL;
}

HDSchedulerHandle hdScheduleAsynchronous(HDSchedulerCallback cb, void *data,
                                         unsigned short priority) {
    (void)priority;
    g_cb = cb;
    g_data = data;
    return 1;
}

void hdUnschedule(HDSchedulerHandle h) { (void)h; g_cb = 0; }

void hdStartScheduler(void) {
    g_run = 1;
    g_started = pthread_create(&g_thread, NULL, scheduler, NULL) == 0;
}

void hdStopScheduler(void) {
    g_run = 0;
    if (g_started) pthread_join(g_thread, NULL);
    g_started = 0;
}

void hdDisableDevice(HHD h) {
    (void)h;
    FILE *f = fopen(LOG_PATH, "w");
    if (!f) return;
    int n = g_ticks < TICKS ? g_ticks : TICKS;
    for (int i = 0; i < n; i++) fprintf(f, "%.17g %.17g\n", g_log_q[i], g_log_tau[i]);
    fprintf(f, "end ticks=%d enabled=%d disabled=1 frames_open=%d\n", g_ticks, g_enabled,
            g_frames_open);
    fclose(f);
}
