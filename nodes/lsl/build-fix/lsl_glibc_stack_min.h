/* Included in every C++ file built under this workspace (.cargo/config.toml): glibc >= 2.34
   defines PTHREAD_STACK_MIN as a sysconf() call, which the Boost.Thread bundled with liblsl 1.13
   (lsl-sys 0.1.1) compares in an #if. Give it glibc's former constant. */
#ifdef __cplusplus
#include <climits>
#ifdef PTHREAD_STACK_MIN
#undef PTHREAD_STACK_MIN
#endif
#define PTHREAD_STACK_MIN 16384
#endif
