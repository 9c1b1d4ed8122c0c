/* The FMI 2 logger an FmuBlock hands to its FMU: formats the printf-style message with
 * its variadic arguments (which ctypes callbacks cannot receive) and passes the text to
 * the sink stored in the componentEnvironment the block gave at instantiation. One sink
 * per instance and no global state, so other importers in the process (fmpy's own
 * logger proxy keeps one process-wide logger) are left alone. */
#include <stdarg.h>
#include <stdio.h>

typedef void (*zts_log_sink)(void *env, const char *instance, int status, const char *category,
                             const char *message);

typedef struct {
    zts_log_sink sink;
} zts_log_env;

void zts_fmi2_logger(void *env, const char *instance, int status, const char *category,
                     const char *message, ...);

void zts_fmi2_logger(void *env, const char *instance, int status, const char *category,
                     const char *message, ...)
{
    char text[4096];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    zts_log_env *e = env;
    if (e && e->sink) e->sink(env, instance, status, category, text);
}
