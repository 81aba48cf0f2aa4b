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

/* ---- Weights files (.grw, docs/weights-format.md) ------------------------
 * A grasprt_weights handle maps one file read-only. Tensor data pointers and
 * names handed out are zero-copy views into the mapping: valid until
 * grasprt_weights_close. A handle may be used from several threads at once
 * (lazy verification caches its results atomically). Error messages start
 * with the file's path and name the tensor or key concerned. */
typedef struct grasprt_weights grasprt_weights;

/* When tensor CRC32Cs are checked (the header CRC always is). */
typedef enum grasprt_verify {
  GRASPRT_VERIFY_OFF = 0,    /* only by grasprt_weights_verify_all */
  GRASPRT_VERIFY_LAZY = 1,   /* on a tensor's first look-up; cached */
  GRASPRT_VERIFY_ON_LOAD = 2 /* every tensor before open returns */
} grasprt_verify;

/* Tensor dtypes: the on-disk enum of the format (never reused). */
typedef enum grasprt_dtype {
  GRASPRT_DTYPE_F32 = 1,
  GRASPRT_DTYPE_F16 = 2,
  GRASPRT_DTYPE_BF16 = 3,
  GRASPRT_DTYPE_F64 = 4,
  GRASPRT_DTYPE_I8 = 5,
  GRASPRT_DTYPE_I16 = 6,
  GRASPRT_DTYPE_I32 = 7,
  GRASPRT_DTYPE_I64 = 8,
  GRASPRT_DTYPE_U8 = 9,
  GRASPRT_DTYPE_U16 = 10,
  GRASPRT_DTYPE_U32 = 11,
  GRASPRT_DTYPE_U64 = 12,
  GRASPRT_DTYPE_BOOL = 13
} grasprt_dtype;

#define GRASPRT_MAX_RANK 8

/* One tensor: contiguous, row-major, little-endian, 64-byte aligned. dtype
 * may be a value newer than this library (data is still the raw bytes). */
typedef struct grasprt_tensor_view {
  const char* name; /* NUL-terminated */
  uint32_t dtype;   /* a grasprt_dtype value */
  uint32_t rank;    /* 0..GRASPRT_MAX_RANK; dims[rank..] are 0 */
  int64_t dims[GRASPRT_MAX_RANK];
  const void* data;     /* NULL only when byte_length is 0 */
  uint64_t byte_length; /* exact bytes at data */
} grasprt_tensor_view;

/* Opens and checks `path` with `verify` a grasprt_verify value (an int, so
 * that a value from a newer header is an error, not undefined behaviour);
 * *out is NULL on failure. An unknown mode is GRASPRT_INVALID_ARGUMENT. Errors: GRASPRT_NOT_FOUND
 * / GRASPRT_IO (OS), GRASPRT_CORRUPT_FILE, GRASPRT_UNSUPPORTED (newer major
 * version), GRASPRT_OUT_OF_RANGE, GRASPRT_CHECKSUM_MISMATCH. */
grasprt_status grasprt_weights_open(const char* path, int verify, grasprt_weights** out,
                                    grasprt_error* err);
/* Unmaps; every view from this handle becomes invalid. NULL is a no-op. */
void grasprt_weights_close(grasprt_weights* weights);
/* Number of tensors (0 for NULL). */
size_t grasprt_weights_tensor_count(const grasprt_weights* weights);
/* Tensor by name / by index in file order. GRASPRT_NOT_FOUND names the
 * tensor; GRASPRT_OUT_OF_RANGE for an index >= count; under
 * GRASPRT_VERIFY_LAZY, GRASPRT_CHECKSUM_MISMATCH if its bytes are corrupt. */
grasprt_status grasprt_weights_find(const grasprt_weights* weights, const char* name,
                                    grasprt_tensor_view* out, grasprt_error* err);
grasprt_status grasprt_weights_tensor_at(const grasprt_weights* weights, size_t index,
                                         grasprt_tensor_view* out, grasprt_error* err);
/* Checks every tensor's CRC32C now; the error names the first failing one. */
grasprt_status grasprt_weights_verify_all(const grasprt_weights* weights, grasprt_error* err);
/* Metadata scalars. GRASPRT_NOT_FOUND names the key; GRASPRT_INVALID_ARGUMENT
 * names the key and its stored type when it is not of the asked kind.
 * _int: any integer type whose value fits int64. _float: any integer or float
 * type, as double. _string: *out is NUL-terminated and owned by the handle
 * (valid until close); *length (length may be NULL) is its byte count.
 * A NULL handle, name, key or out is GRASPRT_INVALID_ARGUMENT. */
grasprt_status grasprt_weights_metadata_int(const grasprt_weights* weights, const char* key,
                                            int64_t* out, grasprt_error* err);
grasprt_status grasprt_weights_metadata_float(const grasprt_weights* weights, const char* key,
                                              double* out, grasprt_error* err);
grasprt_status grasprt_weights_metadata_string(const grasprt_weights* weights, const char* key,
                                               const char** out, size_t* length,
                                               grasprt_error* err);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* GRASPRT_H_ */
