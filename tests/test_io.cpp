// bpc/core/io.hpp: bounded reads of regular files only, atomic writes, checked multiplication, text checks.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <limits>

#include "bpc/core/io.hpp"
#include "golden.hpp"

using namespace bpc;
namespace fs = std::filesystem;
using bpc::test::error_message;

namespace {

struct TempDir {
  fs::path dir = fs::temp_directory_path() / ("bpc_test_io_" + std::to_string(::getpid()));
  TempDir() {
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  ~TempDir() { fs::remove_all(dir); }
  std::string operator/(const std::string& name) const { return (dir / name).string(); }
  size_t n_entries() const { return static_cast<size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator())); }
};

void write(const std::string& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }
std::string read(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

}  // namespace

TEST(Io, CheckedMul) {
  std::int64_t out = -1;
  EXPECT_TRUE(checked_mul(1 << 20, 1 << 20, std::int64_t(1) << 40, out));
  EXPECT_EQ(out, std::int64_t(1) << 40);
  out = 7;
  EXPECT_FALSE(checked_mul(std::int64_t(1) << 32, std::int64_t(1) << 32, std::numeric_limits<std::int64_t>::max(), out));
  EXPECT_EQ(out, 7);  // unchanged on failure
  EXPECT_FALSE(checked_mul((std::int64_t(1) << 20) + 1, 1 << 20, std::int64_t(1) << 40, out));
  EXPECT_FALSE(checked_mul(-1, 5, 100, out));
  EXPECT_TRUE(checked_mul(0, std::numeric_limits<std::int64_t>::max(), 0, out));
  EXPECT_EQ(out, 0);
}

TEST(Io, ReadsOnlyBoundedRegularFiles) {
  TempDir t;
  write(t / "a.txt", "hello");
  EXPECT_EQ(read_regular_file(t / "a.txt", 5, "test"), "hello");
  EXPECT_NE(error_message([&] { read_regular_file(t / "a.txt", 4, "test"); }).find("is 5 bytes, more than the limit of 4"),
            std::string::npos);
  EXPECT_NE(error_message([&] { read_regular_file(t / "none", 4, "test"); }).find("none': not found"), std::string::npos);
  EXPECT_NE(error_message([&] { read_regular_file(t.dir.string(), 4, "test"); }).find("is a directory"), std::string::npos);
  // a FIFO with no writer would block a plain open forever
  ASSERT_EQ(::mkfifo((t / "fifo").c_str(), 0600), 0);
  EXPECT_NE(error_message([&] { read_regular_file(t / "fifo", 1 << 20, "test"); }).find("is a FIFO, not a regular file"),
            std::string::npos);
  // /dev/zero would read until memory runs out
  fs::create_symlink("/dev/zero", t / "zero");
  EXPECT_NE(error_message([&] { read_regular_file(t / "zero", 1 << 20, "test"); }).find("is a character device"),
            std::string::npos);
  EXPECT_NE(error_message([&] { read_regular_file(std::string("a\0b", 3), 4, "test"); }).find("contains a NUL byte"),
            std::string::npos);
}

TEST(Io, AtomicFileReplacesOnlyOnCommit) {
  TempDir t;
  const std::string out = t / "out.bvh";
  write(out, "old");
  {
    AtomicFile f(out, "test output");
    f.write("new content");
    EXPECT_EQ(read(out), "old");  // not yet
  }  // destroyed without commit: the target is untouched and the temporary is gone
  EXPECT_EQ(read(out), "old");
  EXPECT_EQ(t.n_entries(), 1u);
  write_file_atomic(out, "new content", "test output");
  EXPECT_EQ(read(out), "new content");
  EXPECT_EQ(t.n_entries(), 1u);
  // the new file gets the usual permissions (0666 & ~umask), like a plain open
  const mode_t mask = ::umask(0);
  ::umask(mask);
  struct stat st;
  ASSERT_EQ(::stat(out.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0666 & ~mask);
  EXPECT_NE(error_message([&] { write_file_atomic(t / "no/such/dir/x.bvh", "x", "BVH output"); })
                .find("BVH output: cannot open '" + (t / "no/such/dir/x.bvh") + "' for writing"),
            std::string::npos);
  EXPECT_NE(error_message([&] { write_file_atomic(t.dir.string(), "x", "BVH output"); }).find("is a directory"),
            std::string::npos);
  EXPECT_NE(error_message([] { write_file_atomic("/dev/null", "x", "BVH output"); }).find("refusing to replace it"),
            std::string::npos);
}

TEST(Io, CheckText) {
  EXPECT_EQ(error_message([] { check_text("a person walks \xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80", "text"); }), "");
  EXPECT_NE(error_message([] { check_text("a \xff b", "text"); }).find("text: invalid UTF-8 at byte offset 2 (byte 0xff)"),
            std::string::npos);
  EXPECT_NE(error_message([] { check_text("caf\xc3", "text"); }).find("invalid UTF-8 at byte offset 3"), std::string::npos);
  EXPECT_NE(error_message([] { check_text("\xc0\xaf", "text"); }).find("invalid UTF-8"), std::string::npos);      // overlong
  EXPECT_NE(error_message([] { check_text("\xed\xa0\x80", "text"); }).find("invalid UTF-8"), std::string::npos);  // surrogate
  EXPECT_NE(error_message([] { check_text("\xf4\x90\x80\x80", "text"); }).find("invalid UTF-8"), std::string::npos);
  EXPECT_NE(error_message([] { check_text(std::string("walk\0s", 6), "text"); }).find("text: contains a NUL byte at offset 4"),
            std::string::npos);
}
