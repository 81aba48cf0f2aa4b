/* Pure C consumer of the installed grasprt static library.
 * Usage: consumer [SAMPLE.grw]  (a file written by `grasprt make-sample`). */
#include <grasprt.h>
#include <stdio.h>
#include <string.h>

/* Opens the sample through the C API, reads a view and metadata, verifies. */
static int check_weights(const char* path) {
  grasprt_error err;
  grasprt_weights* w = NULL;
  grasprt_tensor_view v;
  int64_t hidden = 0;
  const char* name = NULL;
  size_t len = 0;
  if (grasprt_weights_open(path, GRASPRT_VERIFY_LAZY, &w, &err) != GRASPRT_OK) {
    fprintf(stderr, "open: %s\n", err.message);
    return 10;
  }
  if (grasprt_weights_find(w, "sample.linear.weight", &v, &err) != GRASPRT_OK) return 11;
  if (v.dtype != GRASPRT_DTYPE_F32 || v.rank != 2 || v.dims[0] != 16 || v.dims[1] != 8) return 12;
  if (v.byte_length != 16 * 8 * sizeof(float) || ((size_t)v.data & 63) != 0) return 13;
  if (grasprt_weights_metadata_int(w, "sample.config.hidden_size", &hidden, &err) != GRASPRT_OK ||
      hidden != 16)
    return 14;
  if (grasprt_weights_metadata_string(w, "general.name", &name, &len, &err) != GRASPRT_OK)
    return 15;
  if (grasprt_weights_find(w, "no.such.tensor", &v, &err) != GRASPRT_NOT_FOUND ||
      strstr(err.message, "no.such.tensor") == NULL)
    return 16;
  if (grasprt_weights_verify_all(w, &err) != GRASPRT_OK) return 17;
  printf("weights %s: %zu tensors, '%.*s'\n", path, grasprt_weights_tensor_count(w), (int)len,
         name);
  grasprt_weights_close(w);
  return 0;
}

int main(int argc, char** argv) {
  grasprt_error err;
  if (grasprt_set_num_threads(0, &err) != GRASPRT_INVALID_ARGUMENT) return 1;
  if (strstr(err.message, "thread count") == NULL) return 2;
  if (grasprt_set_num_threads(2, &err) != GRASPRT_OK) return 3;
  if (argc > 1) {
    const int rc = check_weights(argv[1]);
    if (rc != 0) return rc;
  }
  printf("grasprt %s embedded OK\n", grasprt_version());
  return 0;
}
