/* The variadic fmi2CallbackLogger, which stable Rust cannot define. It formats the message with
 * vsnprintf and forwards the finished string to a non-variadic sink that the host stored in the
 * component environment, so the shim needs no Rust symbol and the host exports none. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

typedef void (*fmi2_host_sink_fn)(void *ctx, const char *instance, int status, const char *category,
                                  const char *message);

/* Layout shared with `logger::LogEnv` in Rust (#[repr(C)]). */
struct fmi2_host_env {
    fmi2_host_sink_fn sink;
    void *ctx;
};

void arm_nmpc_fmi2_host_logger(void *env, const char *instance, int status, const char *category,
                               const char *format, ...) {
    struct fmi2_host_env *e = (struct fmi2_host_env *)env;
    char small[512];
    char *message = small;
    char *heap = NULL;
    va_list ap;
    va_list again;

    if (format == NULL) {
        format = "(null format)";
    }
    va_start(ap, format);
    va_copy(again, ap);
    int n = vsnprintf(small, sizeof small, format, ap);
    va_end(ap);
    if (n < 0) {
        message = "(log message could not be formatted)";
    } else if ((size_t)n >= sizeof small) {
        /* Long messages are kept whole: error logs that name the variable must not be cut. */
        heap = (char *)malloc((size_t)n + 1);
        if (heap != NULL) {
            vsnprintf(heap, (size_t)n + 1, format, again);
            message = heap;
        }
    }
    va_end(again);

    if (e != NULL && e->sink != NULL) {
        e->sink(e->ctx, instance, status, category, message);
    } else {
        /* An FMU that lost its environment pointer still gets heard. */
        fprintf(stderr, "[fmi2_host: no environment] %s: %s\n", instance ? instance : "?", message);
    }
    free(heap);
}
