// .npz / .npy reader: numpy-written files (stored, deflate, npy v1-3) and crafted malformed archives.
#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <initializer_list>

#include "bpc/core/npz.hpp"
#include "golden.hpp"
#include "npz_builder.hpp"

using namespace bpc;
using namespace bpc::test;

namespace {

/// Expects fn to throw bpc::Error whose message contains every one of `parts`.
void expect_error(const std::function<void()>& fn, std::initializer_list<const char*> parts) {
  try {
    fn();
    ADD_FAILURE() << "no bpc::Error thrown (expected one mentioning '" << *parts.begin() << "')";
  } catch (const Error& e) {
    const std::string msg = e.what();
    for (const char* p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "message: " << msg << "\nmissing: " << p;
  }
}

NpzFile parse(const Bytes& b, const std::string& label = "mem.npz") { return NpzFile::from_buffer(b.data(), b.size(), label); }

Bytes read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return Bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

void check_sample(const NpzFile& z) {
  EXPECT_EQ(z.names().size(), 8u);
  const auto& f4 = z.at("f4");
  EXPECT_EQ(f4.dtype, DType::F32);
  EXPECT_EQ(f4.shape, (Shape{2, 3}));
  EXPECT_EQ(f4.values<float>(), (std::vector<float>{0, 0.25f, 0.5f, 0.75f, 1.0f, 1.25f}));
  const auto& f8 = z.at("f8");
  EXPECT_EQ(f8.dtype, DType::F64);
  EXPECT_EQ(f8.values<double>()[2], 1e-300);
  EXPECT_DOUBLE_EQ(f8.values<double>()[3], M_PI);
  EXPECT_EQ(z.at("i8").values<std::int64_t>(), (std::vector<std::int64_t>{-3, 0, std::int64_t(1) << 40}));
  EXPECT_EQ(z.at("i4").dtype, DType::I32);
  EXPECT_EQ(z.at("i4").values<std::int64_t>(), (std::vector<std::int64_t>{1, -2, 3, 1 << 30}));
  EXPECT_EQ(z.at("scalar").shape, Shape{});
  EXPECT_EQ(z.at("scalar").values<float>(), std::vector<float>{2.5f});
  EXPECT_EQ(z.at("empty").shape, (Shape{0, 3}));
  EXPECT_EQ(z.at("empty").numel(), 0);
  const auto cube = z.at("cube").tensor();
  EXPECT_EQ(cube.shape, (Shape{2, 3, 4}));
  EXPECT_EQ(cube.data[23], 23.0f);
  EXPECT_TRUE(z.has("nested.name.weight"));
}

}  // namespace

TEST(Npz, NumpyStored) { check_sample(NpzFile::load(data_path("golden/npz_stored.npz"))); }
TEST(Npz, NumpyDeflate) { check_sample(NpzFile::load(data_path("golden/npz_deflate.npz"))); }

TEST(Npz, NpyVersions) {
  for (int v = 1; v <= 3; ++v) {
    const auto a = load_npy(data_path("golden/npy_v" + std::to_string(v) + ".npy"));
    EXPECT_EQ(a.shape, (Shape{2, 3, 4})) << v;
    EXPECT_EQ(a.values<float>()[5], 5.0f) << v;
  }
}

TEST(Npz, BuiltStoredAndDeflateAgree) {
  std::vector<float> v(300);
  for (size_t i = 0; i < v.size(); ++i) v[i] = 0.5f * float(i % 17);
  for (bool deflate : {false, true}) {
    const auto z = parse(make_zip({{"a.npy", npy_f32(v, "(3, 100)"), deflate}, {"b.npy", npy_f32({1, 2}, "(2,)"), deflate}}));
    EXPECT_EQ(z.at("a").shape, (Shape{3, 100}));
    EXPECT_EQ(z.at("a").values<float>(), v);
    EXPECT_EQ(z.at("b").values<float>(), (std::vector<float>{1, 2}));
  }
  for (int ver = 2; ver <= 3; ++ver) {
    const auto z = parse(make_zip({{"x.npy", npy_bytes("<f4", false, "(2,)", 8, ver)}}));
    EXPECT_EQ(z.at("x").shape, Shape{2});
  }
}

TEST(Npz, MissingFileAndEntry) {
  expect_error([] { NpzFile::load("/nonexistent/file.npz"); }, {"/nonexistent/file.npz", "cannot open"});
  const auto z = parse(make_zip({{"a.npy", npy_f32({1}, "(1,)")}}), "m.npz");
  expect_error([&] { z.at("b"); }, {"m.npz", "no entry 'b'"});
}

TEST(Npz, RefusesUnsupportedNpy) {
  auto one = [](Bytes npy) { return make_zip({{"w.npy", std::move(npy)}}); };
  expect_error([&] { parse(one(npy_bytes("<f4", true, "(2, 3)", 24)), "f.npz"); }, {"f.npz", "entry 'w.npy'", "Fortran"});
  expect_error([&] { parse(one(npy_bytes(">f4", false, "(2, 3)", 24))); }, {"entry 'w.npy'", "big-endian", ">f4"});
  expect_error([&] { parse(one(npy_bytes("|O", false, "(2,)", 16))); }, {"entry 'w.npy'", "object"});
  expect_error([&] { parse(one(npy_bytes("|u1", false, "(2,)", 2))); }, {"unsupported dtype", "|u1"});
  expect_error([&] { parse(one(npy_bytes("<f4", false, "(2, 3)", 20))); }, {"truncated data", "[2, 3]", "24", "20"});
  expect_error([&] { parse(one(npy_bytes("<f4", false, "(2, 3)", 28))); }, {"size mismatch", "[2, 3]"});
  expect_error([&] { parse(one(npy_bytes("<f4", false, "(2, x)", 24))); }, {"bad .npy header"});
  Bytes bad_magic = npy_bytes("<f4", false, "(1,)", 4);
  bad_magic[1] = 'X';
  expect_error([&] { parse(one(bad_magic)); }, {"entry 'w.npy'", "bad .npy magic"});
  Bytes bad_version = npy_bytes("<f4", false, "(1,)", 4);
  bad_version[6] = 7;
  expect_error([&] { parse(one(bad_version)); }, {"format version 7"});
  Bytes long_header = npy_bytes("<f4", false, "(1,)", 4);
  long_header[8] = 0xFF;
  long_header[9] = 0xFF;
  expect_error([&] { parse(one(long_header)); }, {"truncated .npy header"});
  expect_error([&] { parse(make_zip({{"w.txt", npy_f32({1}, "(1,)")}})); }, {"entry 'w.txt'", "not an .npy entry"});
}

TEST(Npz, RefusesBadZip) {
  const Bytes good = make_zip({{"a.npy", npy_f32({1, 2, 3}, "(3,)")}, {"b.npy", npy_f32({4}, "(1,)")}});
  ZipLayout lay;
  make_zip({{"a.npy", npy_f32({1, 2, 3}, "(3,)")}, {"b.npy", npy_f32({4}, "(1,)")}}, &lay);
  ASSERT_NO_THROW(parse(good));

  expect_error([] { parse(Bytes(100, 0x41), "junk.npz"); }, {"junk.npz", "not a zip"});
  expect_error([] { parse(Bytes(5, 0)); }, {"truncated file"});

  Bytes b = good;  // local header signature
  b[lay.local[1]] = 'X';
  expect_error([&] { parse(b); }, {"entry 'b.npy'", "bad zip header"});

  b = good;  // central directory signature
  b[lay.cd[0] + 1] = 0;
  expect_error([&] { parse(b); }, {"central directory signature"});

  b = good;  // entry claims more bytes than the file holds
  set32(b, lay.cd[0] + 20, 1u << 30);
  set32(b, lay.cd[0] + 24, 1u << 30);
  expect_error([&] { parse(b, "big.npz"); }, {"big.npz", "entry 'a.npy'", "entry larger than the file"});

  b = good;  // local header offset past the data
  set32(b, lay.cd[1] + 42, static_cast<std::uint32_t>(b.size()));
  expect_error([&] { parse(b); }, {"entry 'b.npy'", "bad zip header"});

  b = good;  // zip64 markers
  set16(b, lay.eocd + 10, 0xFFFF);
  expect_error([&] { parse(b); }, {"zip64"});
  b = good;
  set32(b, lay.cd[0] + 20, 0xFFFFFFFFu);
  expect_error([&] { parse(b); }, {"entry 'a.npy'", "zip64"});

  b = good;  // unsupported compression method (both headers agree)
  set16(b, lay.cd[0] + 10, 12);
  set16(b, lay.local[0] + 8, 12);
  expect_error([&] { parse(b); }, {"compression method 12"});

  b = good;  // corrupt payload byte -> CRC mismatch
  b[lay.local[0] + 30 + 5 + 70] ^= 0x40;
  expect_error([&] { parse(b); }, {"entry 'a.npy'", "CRC-32"});

  b = good;  // central directory larger than the file
  set32(b, lay.eocd + 12, 1u << 20);
  expect_error([&] { parse(b); }, {"central directory"});

  const Bytes dup = make_zip({{"a.npy", npy_f32({1}, "(1,)")}, {"a.npy", npy_f32({1}, "(1,)")}});
  expect_error([&] { parse(dup); }, {"duplicate entry"});
}

TEST(Npz, CorruptDeflate) {
  ZipLayout lay;
  std::vector<float> v(64, 1.0f);
  Bytes b = make_zip({{"a.npy", npy_f32(v, "(64,)"), true}}, &lay);
  for (size_t i = lay.local[0] + 35; i < lay.local[0] + 45; ++i) b[i] ^= 0xA5;
  expect_error([&] { parse(b); }, {"entry 'a.npy'"});
}

// Every truncation and many single-byte corruptions of real numpy files must end in bpc::Error or a clean
// parse, never a crash or an out-of-bounds read (run under ASan/valgrind to check the latter strictly).
TEST(Npz, TruncationsAndCorruptionsNeverCrash) {
  for (const char* f : {"golden/npz_stored.npz", "golden/npz_deflate.npz"}) {
    const Bytes full = read_file(data_path(f));
    ASSERT_GT(full.size(), 100u);
    for (size_t n = 0; n < full.size(); ++n) {
      Bytes cut(full.begin(), full.begin() + static_cast<std::ptrdiff_t>(n));
      EXPECT_THROW(parse(cut), Error) << f << " truncated to " << n;
    }
    std::uint32_t rng = 12345;
    for (int trial = 0; trial < 3000; ++trial) {
      Bytes b = full;
      rng = rng * 1664525u + 1013904223u;
      b[rng % b.size()] ^= static_cast<unsigned char>(1u << ((rng >> 24) & 7));
      try {
        parse(b);
      } catch (const Error&) {
      }
    }
  }
}

TEST(Npy, StandaloneErrors) {
  const Bytes b = npy_bytes("<f8", false, "(3,)", 24);
  EXPECT_EQ(parse_npy(b.data(), b.size(), "x").values<double>().size(), 3u);
  expect_error([&] { parse_npy(b.data(), 9, "x.npy"); }, {"x.npy", "truncated"});
  expect_error([&] { parse_npy(b.data(), b.size() - 1, "x.npy"); }, {"truncated data"});
}

// Issue #12: the shape product is checked as it is multiplied ((2^32, 2^32) used to wrap to 0 and pass as an
// empty array), entries may not overlap (a small file listing one blob many times inflated it many times),
// and an archive's entries inflate within a budget.
TEST(Npz, ShapeProductOverflowIsRefused) {
  for (const char* shape : {"(4294967296, 4294967296)", "(1099511627776, 2)", "(65536, 65536, 65536, 65536)"}) {
    const Bytes b = npy_bytes("<f4", false, shape, 0);
    expect_error([&] { parse_npy(b.data(), b.size(), "big.npy"); }, {"big.npy", "is too large"});
  }
  const Bytes zero = npy_bytes("<f4", false, "(0, 1099511627776)", 0);  // empty, and no overflow
  EXPECT_EQ(parse_npy(zero.data(), zero.size(), "zero.npy").numel(), 0);
}

TEST(Npz, OverlappingEntriesAreRefused) {
  const Bytes x = npy_f32({1, 2, 3}, "(3,)");
  ZipLayout lay;
  Bytes b = make_zip({{"a.npy", x}, {"b.npy", x}}, &lay);
  ASSERT_NO_THROW(parse(b));
  set32(b, lay.cd[1] + 42, static_cast<std::uint32_t>(lay.local[0]));  // b.npy's record points at a.npy's data
  expect_error([&] { parse(b, "bomb.npz"); }, {"bomb.npz", "entry 'b.npy'", "overlaps another entry"});
}

TEST(Npz, InflationBudget) {
  std::vector<float> v(1000, 0.0f);  // 4 KB that deflate to a few bytes
  const Bytes b = make_zip({{"a.npy", npy_f32(v, "(1000,)"), true}, {"b.npy", npy_f32(v, "(1000,)"), true}});
  EXPECT_NO_THROW(NpzFile::from_buffer(b.data(), b.size(), "ok.npz", 10000));
  expect_error([&] { NpzFile::from_buffer(b.data(), b.size(), "z.npz", 6000); },
               {"z.npz", "entry 'b.npy'", "inflates to more than 6000 bytes"});
}

TEST(Npz, NonFiniteValuesAreVisible) {
  const auto z = parse(make_zip({{"a.npy", npy_f32({1, NAN, 3}, "(3,)")}, {"b.npy", npy_f32({1, 2}, "(2,)")}}));
  EXPECT_FALSE(z.at("a").all_finite());
  EXPECT_TRUE(z.at("b").all_finite());
}
