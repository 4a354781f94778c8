/* An LD_PRELOAD shim that makes a disk fill up or fail, for the I/O fault tests (t3200).
 *
 * It wraps the write calls that xmap and libgit2 make on files (write, pwrite, writev, fsync,
 * fdatasync), and only for regular files under XMAP_FAULT_DIR; everything else (the terminal,
 * pipes, sockets, other directories) passes through untouched.
 *
 *   XMAP_FAULT_DIR=PATH        where faults happen (required; an absolute, resolved path)
 *   XMAP_FAULT_SPACE=N         the disk holds N more bytes: a write beyond them is cut short,
 *                              the next fails with ENOSPC, as a full file system does
 *   XMAP_FAULT_FSYNC=EIO       every fsync and fdatasync fails with EIO
 *   XMAP_FAULT_COUNT=FILE      appends the bytes written under the directory to FILE at exit
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/uio.h>
#include <unistd.h>

static const char* fault_dir;
static size_t fault_dir_len;
static long long space = -1; /* bytes left; -1: unlimited */
static int fsync_eio;
static unsigned long long written;
static const char* count_file;

static ssize_t (*real_write)(int, const void*, size_t);
static ssize_t (*real_pwrite)(int, const void*, size_t, off_t);
static ssize_t (*real_pwrite64)(int, const void*, size_t, off_t);
static ssize_t (*real_writev)(int, const struct iovec*, int);
static int (*real_fsync)(int);
static int (*real_fdatasync)(int);

static void report(void) {
  if (!count_file) return;
  int fd = open(count_file, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) return;
  char buf[32];
  int n = snprintf(buf, sizeof buf, "%llu\n", written);
  if (n > 0) real_write(fd, buf, (size_t)n);
  close(fd);
}

__attribute__((constructor)) static void init(void) {
  real_write = (ssize_t(*)(int, const void*, size_t))dlsym(RTLD_NEXT, "write");
  real_pwrite = (ssize_t(*)(int, const void*, size_t, off_t))dlsym(RTLD_NEXT, "pwrite");
  real_pwrite64 = (ssize_t(*)(int, const void*, size_t, off_t))dlsym(RTLD_NEXT, "pwrite64");
  real_writev = (ssize_t(*)(int, const struct iovec*, int))dlsym(RTLD_NEXT, "writev");
  real_fsync = (int (*)(int))dlsym(RTLD_NEXT, "fsync");
  real_fdatasync = (int (*)(int))dlsym(RTLD_NEXT, "fdatasync");
  fault_dir = getenv("XMAP_FAULT_DIR");
  fault_dir_len = fault_dir ? strlen(fault_dir) : 0;
  const char* s = getenv("XMAP_FAULT_SPACE");
  if (s && *s) space = atoll(s);
  const char* f = getenv("XMAP_FAULT_FSYNC");
  fsync_eio = f && strcmp(f, "EIO") == 0;
  count_file = getenv("XMAP_FAULT_COUNT");
  if (count_file) atexit(report);
}

/* Whether fd is a regular file under the fault directory. */
static int in_scope(int fd) {
  if (!fault_dir_len) return 0;
  struct stat st;
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) return 0;
  char link[64], path[4096];
  snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  ssize_t n = readlink(link, path, sizeof path - 1);
  if (n <= 0) return 0;
  path[n] = 0;
  return strncmp(path, fault_dir, fault_dir_len) == 0 &&
         (path[fault_dir_len] == '/' || path[fault_dir_len] == 0);
}

/* How much of a `count`-byte write fits; -1 with ENOSPC when nothing does. */
static ssize_t allowed(size_t count) {
  if (space < 0) return (ssize_t)count;
  if (count == 0) return 0;
  if (space == 0) {
    errno = ENOSPC;
    return -1;
  }
  return (ssize_t)((long long)count < space ? (long long)count : space);
}

static void consumed(ssize_t n) {
  if (n <= 0) return;
  written += (unsigned long long)n;
  if (space >= 0) space -= n;
}

ssize_t write(int fd, const void* buf, size_t count) {
  if (!in_scope(fd)) return real_write(fd, buf, count);
  ssize_t ok = allowed(count);
  if (ok < 0) return -1;
  ssize_t n = real_write(fd, buf, (size_t)ok);
  consumed(n);
  return n;
}

static ssize_t guarded_pwrite(ssize_t (*real)(int, const void*, size_t, off_t), int fd, const void* buf,
                              size_t count, off_t off) {
  if (!in_scope(fd)) return real(fd, buf, count, off);
  ssize_t ok = allowed(count);
  if (ok < 0) return -1;
  ssize_t n = real(fd, buf, (size_t)ok, off);
  consumed(n);
  return n;
}

ssize_t pwrite(int fd, const void* buf, size_t count, off_t off) {
  return guarded_pwrite(real_pwrite, fd, buf, count, off);
}

ssize_t pwrite64(int fd, const void* buf, size_t count, off_t off) {
  return guarded_pwrite(real_pwrite64, fd, buf, count, off);
}

ssize_t writev(int fd, const struct iovec* iov, int iovcnt) {
  if (!in_scope(fd) || iovcnt <= 0) return real_writev(fd, iov, iovcnt);
  /* Only the first buffer: a short write is always allowed. */
  return write(fd, iov[0].iov_base, iov[0].iov_len);
}

int fsync(int fd) {
  if (fsync_eio && in_scope(fd)) {
    errno = EIO;
    return -1;
  }
  return real_fsync(fd);
}

int fdatasync(int fd) {
  if (fsync_eio && in_scope(fd)) {
    errno = EIO;
    return -1;
  }
  return real_fdatasync(fd);
}
