/* tests/c_check.h - the CHECK macro of the C API tests (test_c_api.c, test_c_hooks.c): a failed condition is
 * printed with bpc_last_error() and counted in g_failures (the test's exit status). C89. */
#ifndef BPC_TESTS_C_CHECK_H
#define BPC_TESTS_C_CHECK_H

#include <stdio.h>

#include "bpc/bpc.h"

#ifndef BPC_DATA_DIR
#define BPC_DATA_DIR "data"
#endif

static int g_failures = 0;

#define CHECK(cond)                                                                                      \
  do {                                                                                                   \
    if (!(cond)) {                                                                                       \
      fprintf(stderr, "%s:%d: CHECK failed: %s (last error: %s)\n", __FILE__, __LINE__, #cond, bpc_last_error()); \
      ++g_failures;                                                                                      \
    }                                                                                                    \
  } while (0)

#endif
