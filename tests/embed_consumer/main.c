/* Pure C consumer of the installed grasprt static library. */
#include <grasprt.h>
#include <stdio.h>
#include <string.h>

int main(void) {
  grasprt_error err;
  if (grasprt_set_num_threads(0, &err) != GRASPRT_INVALID_ARGUMENT) return 1;
  if (strstr(err.message, "thread count") == NULL) return 2;
  if (grasprt_set_num_threads(2, &err) != GRASPRT_OK) return 3;
  printf("grasprt %s embedded OK\n", grasprt_version());
  return 0;
}
