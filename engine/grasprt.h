/* grasprt C API: the stable boundary for embedding the engine (e.g. in a
 * robot controller). Plain C, no exceptions cross it: every entry point
 * returns a grasprt_status and, on failure, fills the caller's grasprt_error
 * (may be NULL) with the code and a message naming what is wrong.
 *
 * Thread safety: handles are not shared between threads unless a function
 * says so; distinct handles may be used concurrently.
 */
#ifndef GRASPRT_H_
#define GRASPRT_H_

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Same values as grasprt::ErrorCode; never reused. */
typedef enum grasprt_status {
  GRASPRT_OK = 0,
  GRASPRT_INVALID_ARGUMENT = 1,
  GRASPRT_NOT_FOUND = 2,
  GRASPRT_IO = 3,
  GRASPRT_CORRUPT_FILE = 4,
  GRASPRT_UNSUPPORTED = 5,
  GRASPRT_CHECKSUM_MISMATCH = 6,
  GRASPRT_OUT_OF_RANGE = 7,
  GRASPRT_SHAPE_MISMATCH = 8,
  GRASPRT_OUT_OF_MEMORY = 9,
  GRASPRT_NO_CONVERGENCE = 10,
  GRASPRT_INTERNAL = 11
} grasprt_status;

typedef struct grasprt_error {
  grasprt_status code;
  char message[1024]; /* NUL-terminated, truncated if longer */
} grasprt_error;

/* "0.1.0". */
const char* grasprt_version(void);
/* Thread count for every later call (>= 1). */
grasprt_status grasprt_set_num_threads(int threads, grasprt_error* err);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* GRASPRT_H_ */
