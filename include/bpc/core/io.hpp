// bpc/core/io.hpp - the one place for what every loader and writer must do safely (issue #12):
//   checked_mul         size arithmetic on numbers read from a file (no silent overflow)
//   read_regular_file   a bounded read of a regular file (no FIFO hang, no /dev/zero, a size limit)
//   AtomicFile          an output written to a temporary file in the same folder, then renamed over the target
//                       (a failed or interrupted write never leaves a truncated file where the old one was)
//   check_text          text input: valid UTF-8 without NUL bytes
// POSIX (Linux, macOS): open/fstat/rename.
#pragma once

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <system_error>

#include "bpc/core/error.hpp"

namespace bpc {

/// Largest input files the loaders read (docs/api.md, "Guarantees"). A model component is a zip without zip64,
/// hence < 4 GiB; JSON files (model.json, skeleton.json, batch job files) and BVH files are text.
constexpr std::uint64_t kMaxNpzFileBytes = (std::uint64_t(1) << 32) - 1;
constexpr std::uint64_t kMaxJsonFileBytes = std::uint64_t(64) << 20;
constexpr std::uint64_t kMaxBvhFileBytes = std::uint64_t(256) << 20;

/// a * b for sizes read from a file: false (out unchanged) when the product exceeds `limit`; a, b >= 0.
inline bool checked_mul(std::int64_t a, std::int64_t b, std::int64_t limit, std::int64_t& out) {
  if (a < 0 || b < 0) return false;
  if (a != 0 && b > limit / a) return false;
  out = a * b;
  return out <= limit;
}

namespace detail {
inline std::string errno_text(int e) { return std::error_code(e, std::generic_category()).message(); }
inline void check_path(const std::string& path, const std::string& what) {
  BPC_CHECK(!path.empty(), what, ": empty file name");
  BPC_CHECK(path.find('\0') == std::string::npos, what, ": file name '", path.c_str(), "...' contains a NUL byte");
}
inline const char* file_kind(mode_t m) {
  return S_ISDIR(m) ? "a directory" : S_ISFIFO(m) ? "a FIFO" : S_ISCHR(m) ? "a character device"
       : S_ISBLK(m) ? "a block device" : S_ISSOCK(m) ? "a socket" : "not a regular file";
}
}  // namespace detail

/// The whole content of the regular file `path`, at most `max_bytes` long. Opened non-blocking, so a FIFO is
/// refused instead of waiting for a writer; devices, directories and sockets are refused too (a symlink is
/// followed and judged by its target). Errors name `what`, the file and the problem.
inline std::string read_regular_file(const std::string& path, std::uint64_t max_bytes, const std::string& what) {
  detail::check_path(path, what);
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    fail(what, ": cannot open file '", path, "': ", e == ENOENT ? std::string("not found") : detail::errno_text(e));
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st;
  BPC_CHECK(::fstat(fd, &st) == 0, what, ": cannot stat '", path, "' (", detail::errno_text(errno), ")");
  BPC_CHECK(S_ISREG(st.st_mode), what, ": '", path, "' is ", detail::file_kind(st.st_mode),
            ", not a regular file");
  BPC_CHECK(static_cast<std::uint64_t>(st.st_size) <= max_bytes, what, ": '", path, "' is ", st.st_size,
            " bytes, more than the limit of ", max_bytes, " bytes");
  std::string out(static_cast<size_t>(st.st_size), '\0');
  size_t got = 0;
  while (got < out.size()) {
    const ssize_t r = ::read(fd, &out[got], out.size() - got);
    if (r < 0 && errno == EINTR) continue;
    BPC_CHECK(r >= 0, what, ": read error on '", path, "' (", detail::errno_text(errno), ")");
    if (r == 0) break;  // the file shrank while being read
    got += static_cast<size_t>(r);
  }
  out.resize(got);
  return out;
}

/// An output file written atomically: the bytes go to a new temporary file next to `path` (same folder, so the
/// rename cannot cross file systems), commit() renames it over `path`. Until commit() the target is untouched;
/// the destructor removes an uncommitted temporary. Refuses a target that exists and is not a regular file
/// (a directory, a device, a FIFO).
class AtomicFile {
 public:
  AtomicFile(const std::string& path, const std::string& what) : path_(path), what_(what) {
    detail::check_path(path, what);
    struct stat st;
    if (::stat(path.c_str(), &st) == 0)
      BPC_CHECK(S_ISREG(st.st_mode), what, ": '", path, "' is ", detail::file_kind(st.st_mode),
                ", not a regular file; refusing to replace it");
    static std::atomic<unsigned> counter{0};
    for (int attempt = 0; fd_ < 0; ++attempt) {
      tmp_ = path + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
      fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);  // 0666 & ~umask, as ofstream
      if (fd_ < 0 && !(errno == EEXIST && attempt < 100)) {
        const int e = errno;
        tmp_.clear();
        fail(what, ": cannot open '", path, "' for writing (", detail::errno_text(e), ")");
      }
    }
  }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile() {
    if (fd_ >= 0) ::close(fd_);
    if (!tmp_.empty()) ::unlink(tmp_.c_str());
  }

  /// Appends bytes to the temporary file.
  void write(const std::string& bytes) {
    BPC_CHECK(fd_ >= 0, what_, ": '", path_, "' is already committed");
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t r = ::write(fd_, bytes.data() + done, bytes.size() - done);
      if (r < 0 && errno == EINTR) continue;
      BPC_CHECK(r > 0, what_, ": error writing '", path_, "' (", detail::errno_text(errno), ")");
      done += static_cast<size_t>(r);
    }
  }
  /// Flushes the temporary file to disk and renames it over the target.
  void commit() {
    BPC_CHECK(fd_ >= 0, what_, ": '", path_, "' is already committed");
    const bool synced = ::fsync(fd_) == 0;
    const int e_sync = errno;
    const bool closed = ::close(fd_) == 0;
    fd_ = -1;
    BPC_CHECK(synced && closed, what_, ": error writing '", path_, "' (", detail::errno_text(e_sync), ")");
    BPC_CHECK(::rename(tmp_.c_str(), path_.c_str()) == 0, what_, ": cannot replace '", path_, "' (",
              detail::errno_text(errno), ")");
    tmp_.clear();
  }

 private:
  std::string path_, what_, tmp_;
  int fd_ = -1;
};

/// AtomicFile in one call.
inline void write_file_atomic(const std::string& path, const std::string& bytes, const std::string& what) {
  AtomicFile f(path, what);
  f.write(bytes);
  f.commit();
}

/// True when `a` and `b` name the same file (existing: same inode; else the same normalised path).
inline bool same_file(const std::string& a, const std::string& b) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return fs::weakly_canonical(a, ec) == fs::weakly_canonical(b, ec);
}

/// Throws unless `s` is valid UTF-8 (no overlong forms, surrogates or code points above U+10FFFF) without NUL
/// bytes; the message names `what` and the byte offset.
inline void check_text(const std::string& s, const std::string& what) {
  const auto* p = reinterpret_cast<const unsigned char*>(s.data());
  const size_t n = s.size();
  for (size_t i = 0; i < n;) {
    const unsigned c = p[i];
    BPC_CHECK(c != 0, what, ": contains a NUL byte at offset ", i);
    size_t len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
    bool ok = len != 0 && i + len <= n;
    std::uint32_t cp = len == 1 ? c : len == 2 ? (c & 0x1F) : len == 3 ? (c & 0x0F) : (c & 0x07);
    for (size_t k = 1; ok && k < len; ++k) {
      ok = (p[i + k] & 0xC0) == 0x80;
      cp = (cp << 6) | (p[i + k] & 0x3F);
    }
    if (ok) {
      static const std::uint32_t min_cp[5] = {0, 0, 0x80, 0x800, 0x10000};
      ok = cp >= min_cp[len] && cp <= 0x10FFFF && !(cp >= 0xD800 && cp <= 0xDFFF);
    }
    BPC_CHECK(ok, what, ": invalid UTF-8 at byte offset ", i, " (byte 0x", "0123456789abcdef"[c >> 4],
              "0123456789abcdef"[c & 15], ")");
    i += len;
  }
}

}  // namespace bpc
