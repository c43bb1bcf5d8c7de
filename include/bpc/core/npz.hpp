// bpc/core/npz.hpp - reader for numpy .npy arrays and .npz archives (numpy.savez / savez_compressed).
//
// Supported: zip archives with stored (method 0) or deflate (method 8, zlib raw inflate) entries, read
// through the central directory (CRC-32 checked); .npy format versions 1, 2 and 3; dtypes '<f4', '<f8',
// '<i8', '<i4'; C order. Refused with a bpc::Error that names the file, the entry and the problem:
// Fortran order, big-endian data, object / structured / other dtypes, truncated data, bad magic or zip
// signatures, entries extending past the file, shape/size mismatches, encrypted entries, zip64 archives
// (never needed for weights under 4 GiB). The parser never reads outside the buffer it was given.
// Memory bounds: a shape of at most 2^40 elements (checked multiplication); zip entries that overlap are
// refused (one compressed blob listed many times would inflate many times), an entry inflates to at most
// 1032 times its compressed size (deflate's maximum) and a whole archive to at most kMaxNpzInflatedBytes.
#pragma once

#include <zlib.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include "bpc/core/error.hpp"
#include "bpc/core/io.hpp"
#include "bpc/core/tensor.hpp"

#if defined(__BYTE_ORDER__) && (__BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__)
#error "bpc's npz reader assumes a little-endian host"
#endif

namespace bpc {

/// Largest array (elements) and largest total of inflated entry bytes per archive the reader accepts.
constexpr std::int64_t kMaxNpyElements = std::int64_t(1) << 40;
constexpr std::uint64_t kMaxNpzInflatedBytes = std::uint64_t(4) << 30;

/// Element type of an .npy array.
enum class DType { F32, F64, I64, I32 };

/// Item size in bytes of a dtype.
inline size_t dtype_size(DType t) { return (t == DType::F32 || t == DType::I32) ? 4 : 8; }
/// numpy spelling of a dtype ("<f4", ...).
inline const char* dtype_name(DType t) {
  switch (t) {
    case DType::F32: return "<f4";
    case DType::F64: return "<f8";
    case DType::I64: return "<i8";
    default: return "<i4";
  }
}

/// One array read from an .npy file or .npz entry: dtype, shape and the raw little-endian C-order bytes.
struct NpyArray {
  DType dtype = DType::F32;
  Shape shape;                     ///< numpy shape ({} for a 0-d scalar)
  std::vector<unsigned char> raw;  ///< numel * dtype_size bytes

  /// Number of elements.
  std::int64_t numel() const { return shape_numel(shape); }

  /// Values converted to T (any dtype converts; int -> float rounds as static_cast does).
  template <class T>
  std::vector<T> values() const {
    std::vector<T> out(static_cast<size_t>(numel()));
    const unsigned char* p = raw.data();
    for (size_t i = 0; i < out.size(); ++i) {
      switch (dtype) {
        case DType::F32: { float v; std::memcpy(&v, p + 4 * i, 4); out[i] = static_cast<T>(v); break; }
        case DType::F64: { double v; std::memcpy(&v, p + 8 * i, 8); out[i] = static_cast<T>(v); break; }
        case DType::I64: { std::int64_t v; std::memcpy(&v, p + 8 * i, 8); out[i] = static_cast<T>(v); break; }
        case DType::I32: { std::int32_t v; std::memcpy(&v, p + 4 * i, 4); out[i] = static_cast<T>(v); break; }
      }
    }
    return out;
  }
  /// False when a floating-point array holds a NaN or an infinity (integer arrays are always finite).
  bool all_finite() const {
    if (dtype == DType::F32) {
      for (const float v : values<float>())
        if (!std::isfinite(v)) return false;
    } else if (dtype == DType::F64) {
      for (const double v : values<double>())
        if (!std::isfinite(v)) return false;
    }
    return true;
  }
  /// The array as a float32 tensor (converting from f8 / integers).
  Tensor tensor() const { return Tensor{shape, values<float>()}; }
};

/// Builds a float32 NpyArray of `shape` from C-order values (tests, synthetic weights).
inline NpyArray make_f32_array(const Shape& shape, const std::vector<float>& values) {
  BPC_CHECK(static_cast<std::int64_t>(values.size()) == shape_numel(shape), "make_f32_array: ", values.size(),
            " values for shape ", shape_str(shape));
  NpyArray a;
  a.dtype = DType::F32;
  a.shape = shape;
  a.raw.resize(values.size() * 4);
  if (!values.empty()) std::memcpy(a.raw.data(), values.data(), a.raw.size());
  return a;
}

namespace detail {

inline std::uint16_t rd16(const unsigned char* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
inline std::uint32_t rd32(const unsigned char* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

/// Minimal parser of the python-dict header of an .npy file.
struct NpyHeaderParser {
  const std::string& h;
  const std::string& where;
  size_t pos = 0;

  [[noreturn]] void bad(const std::string& what) const { fail(where, ": bad .npy header (", what, "): ", h); }
  void skip_ws() {
    while (pos < h.size() && (h[pos] == ' ' || h[pos] == '\t' || h[pos] == '\n')) ++pos;
  }
  /// Positions the parser just after "'key':" (or "\"key\":").
  void find_key(const char* key) {
    for (const char* q : {"'", "\""}) {
      const std::string k = std::string(q) + key + q;
      size_t at = h.find(k);
      if (at != std::string::npos) {
        pos = at + k.size();
        skip_ws();
        if (pos >= h.size() || h[pos] != ':') bad(std::string("no ':' after ") + key);
        ++pos;
        skip_ws();
        return;
      }
    }
    bad(std::string("missing key ") + key);
  }
  std::string descr() {
    find_key("descr");
    if (pos >= h.size()) bad("empty descr");
    if (h[pos] == '[') fail(where, ": structured dtypes are not supported (descr ", h.substr(pos, 40), ")");
    const char q = h[pos];
    if (q != '\'' && q != '"') bad("descr is not a string");
    size_t end = h.find(q, pos + 1);
    if (end == std::string::npos) bad("unterminated descr");
    return h.substr(pos + 1, end - pos - 1);
  }
  bool fortran_order() {
    find_key("fortran_order");
    if (h.compare(pos, 4, "True") == 0) return true;
    if (h.compare(pos, 5, "False") == 0) return false;
    bad("fortran_order is neither True nor False");
  }
  Shape shape() {
    find_key("shape");
    if (pos >= h.size() || h[pos] != '(') bad("shape is not a tuple");
    ++pos;
    Shape s;
    for (;;) {
      skip_ws();
      if (pos >= h.size()) bad("unterminated shape");
      if (h[pos] == ')') break;
      if (h[pos] < '0' || h[pos] > '9') bad("non-integer dimension");
      std::int64_t v = 0;
      while (pos < h.size() && h[pos] >= '0' && h[pos] <= '9') {
        v = v * 10 + (h[pos] - '0');
        if (v > (std::int64_t(1) << 40)) bad("dimension too large");
        ++pos;
      }
      s.push_back(v);
      skip_ws();
      if (pos < h.size() && h[pos] == ',') ++pos;
    }
    return s;
  }
};

}  // namespace detail

/// Parses one .npy image of `size` bytes at `data`. `where` names the source in error messages
/// (e.g. "npz 'model.npz': entry 'weight'"). Throws bpc::Error on anything unsupported or malformed.
inline NpyArray parse_npy(const unsigned char* data, size_t size, const std::string& where) {
  static const unsigned char magic[6] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
  BPC_CHECK(size >= 10, where, ": truncated .npy (", size, " bytes, need at least 10)");
  BPC_CHECK(std::memcmp(data, magic, 6) == 0, where, ": bad .npy magic (not a numpy array)");
  const unsigned major = data[6];
  BPC_CHECK(major >= 1 && major <= 3, where, ": unsupported .npy format version ", major, ".", unsigned(data[7]));
  size_t header_len, header_off;
  if (major == 1) {
    header_len = detail::rd16(data + 8);
    header_off = 10;
  } else {
    BPC_CHECK(size >= 12, where, ": truncated .npy header");
    header_len = detail::rd32(data + 8);
    header_off = 12;
  }
  BPC_CHECK(header_len <= size - header_off, where, ": truncated .npy header (header claims ", header_len,
            " bytes, ", size - header_off, " available)");
  const std::string header(reinterpret_cast<const char*>(data + header_off), header_len);
  detail::NpyHeaderParser p{header, where};
  const std::string descr = p.descr();
  NpyArray a;
  if (descr == "<f4") a.dtype = DType::F32;
  else if (descr == "<f8") a.dtype = DType::F64;
  else if (descr == "<i8") a.dtype = DType::I64;
  else if (descr == "<i4") a.dtype = DType::I32;
  else if (descr.size() >= 2 && descr[0] == '>' && descr[1] != '>')
    fail(where, ": big-endian dtype '", descr, "' is not supported (save little-endian arrays)");
  else if (descr.find('O') != std::string::npos)
    fail(where, ": object arrays (dtype '", descr, "') are not supported");
  else
    fail(where, ": unsupported dtype '", descr, "' (supported: <f4, <f8, <i8, <i4)");
  BPC_CHECK(!p.fortran_order(), where, ": Fortran-order arrays are not supported (save with C order)");
  a.shape = p.shape();
  std::int64_t n = 1;
  for (auto d : a.shape)
    BPC_CHECK(checked_mul(n, d, kMaxNpyElements, n), where, ": shape ", shape_str(a.shape), " is too large (more than 2^40 elements)");
  const size_t nbytes = static_cast<size_t>(n) * dtype_size(a.dtype);
  const size_t avail = size - header_off - header_len;
  BPC_CHECK(avail >= nbytes, where, ": truncated data: shape ", shape_str(a.shape), " ", descr, " needs ", nbytes,
            " bytes, only ", avail, " present");
  BPC_CHECK(avail == nbytes, where, ": size mismatch: shape ", shape_str(a.shape), " ", descr, " needs ", nbytes,
            " bytes, but ", avail, " bytes follow the header");
  const unsigned char* body = data + header_off + header_len;
  a.raw.assign(body, body + nbytes);
  return a;
}

/// The arrays of an .npz archive, keyed by entry name without the ".npy" suffix.
class NpzFile {
 public:
  /// Reads and fully validates the archive at `path`.
  static NpzFile load(const std::string& path) {
    const std::string buf = read_regular_file(path, kMaxNpzFileBytes, "npz '" + path + "'");
    return from_buffer(buf.data(), buf.size(), path);
  }

  /// Parses an archive held in memory; `label` stands for the file name in error messages. The entries may
  /// inflate to at most `max_inflated` bytes in all.
  static NpzFile from_buffer(const void* data, size_t size, const std::string& label,
                             std::uint64_t max_inflated = kMaxNpzInflatedBytes) {
    NpzFile z;
    z.label_ = label;
    z.parse(static_cast<const unsigned char*>(data), size, max_inflated);
    return z;
  }

  /// The name given at load time (path or label).
  const std::string& label() const { return label_; }
  /// True when the archive holds `name` (without ".npy").
  bool has(const std::string& name) const { return arrays_.count(name) != 0; }
  /// The array `name`; throws naming the file and the entry when absent.
  const NpyArray& at(const std::string& name) const {
    auto it = arrays_.find(name);
    BPC_CHECK(it != arrays_.end(), "npz '", label_, "': no entry '", name, "'");
    return it->second;
  }
  /// Every entry, sorted by name.
  const std::map<std::string, NpyArray>& arrays() const { return arrays_; }
  /// The entries whose names start with `prefix`, renamed without it (e.g. the "w." weights of a golden file,
  /// or one component of a multi-component archive). The label becomes "label[prefix]".
  NpzFile with_prefix(const std::string& prefix) const {
    NpzFile z;
    z.label_ = label_ + "[" + prefix + "]";
    for (auto& kv : arrays_)
      if (kv.first.compare(0, prefix.size(), prefix) == 0) z.arrays_.emplace(kv.first.substr(prefix.size()), kv.second);
    return z;
  }
  /// Builds an archive from arrays already in memory (tests, synthetic weights).
  static NpzFile from_arrays(std::map<std::string, NpyArray> arrays, const std::string& label) {
    NpzFile z;
    z.label_ = label;
    z.arrays_ = std::move(arrays);
    return z;
  }
  /// Entry names, sorted.
  std::vector<std::string> names() const {
    std::vector<std::string> n;
    for (auto& kv : arrays_) n.push_back(kv.first);
    return n;
  }

 private:
  std::string label_;
  std::map<std::string, NpyArray> arrays_;

  void parse(const unsigned char* d, size_t n, std::uint64_t max_inflated) {
    using detail::rd16;
    using detail::rd32;
    const std::string where = "npz '" + label_ + "'";
    BPC_CHECK(n >= 22, where, ": truncated file (", n, " bytes): not a zip archive");
    // End of central directory record: search backwards over a possible archive comment.
    size_t eocd = std::string::npos;
    const size_t lowest = n > 22 + 65535 ? n - 22 - 65535 : 0;
    for (size_t i = n - 22 + 1; i-- > lowest;) {
      if (rd32(d + i) == 0x06054b50u) { eocd = i; break; }
    }
    BPC_CHECK(eocd != std::string::npos, where, ": bad zip file (no end-of-central-directory record; truncated or not a zip)");
    const std::uint16_t n_entries = rd16(d + eocd + 10);
    const std::uint32_t cd_size = rd32(d + eocd + 12), cd_off = rd32(d + eocd + 16);
    BPC_CHECK(n_entries != 0xFFFF && cd_size != 0xFFFFFFFFu && cd_off != 0xFFFFFFFFu, where,
              ": zip64 archives are not supported");
    BPC_CHECK(rd16(d + eocd + 4) == 0 && rd16(d + eocd + 6) == 0, where, ": multi-disk zip archives are not supported");
    BPC_CHECK(std::uint64_t(cd_off) + cd_size <= eocd, where, ": bad zip file (central directory at ", cd_off, "+", cd_size,
              " overlaps the end record at ", eocd, ")");
    size_t p = cd_off;
    const size_t cd_end = size_t(cd_off) + cd_size;
    std::map<size_t, size_t> spans;  // [local header, end of data) of every entry so far, by start
    std::uint64_t inflated = 0;
    for (unsigned e = 0; e < n_entries; ++e) {
      BPC_CHECK(p + 46 <= cd_end, where, ": bad zip file (central directory truncated at entry ", e, ")");
      BPC_CHECK(rd32(d + p) == 0x02014b50u, where, ": bad zip file (bad central directory signature at entry ", e, ")");
      const std::uint16_t flags = rd16(d + p + 8), method = rd16(d + p + 10);
      const std::uint32_t crc = rd32(d + p + 16), csize = rd32(d + p + 20), usize = rd32(d + p + 24);
      const std::uint16_t name_len = rd16(d + p + 28), extra_len = rd16(d + p + 30), comment_len = rd16(d + p + 32);
      const std::uint32_t local = rd32(d + p + 42);
      BPC_CHECK(p + 46 + name_len <= cd_end, where, ": bad zip file (entry name runs past the central directory)");
      const std::string fname(reinterpret_cast<const char*>(d + p + 46), name_len);
      const std::string ew = where + ": entry '" + fname + "'";
      p += 46 + size_t(name_len) + extra_len + comment_len;
      BPC_CHECK(p <= cd_end, ew, ": bad zip file (central directory record runs past its end)");
      BPC_CHECK(csize != 0xFFFFFFFFu && usize != 0xFFFFFFFFu && local != 0xFFFFFFFFu, ew, ": zip64 entries are not supported");
      BPC_CHECK(!(flags & 1u), ew, ": encrypted entries are not supported");
      // Local file header: only its name and extra lengths are used (sizes come from the central directory).
      BPC_CHECK(std::uint64_t(local) + 30 <= cd_off, ew, ": bad zip header (local header at ", local, " is past the data area)");
      BPC_CHECK(rd32(d + local) == 0x04034b50u, ew, ": bad zip header (bad local header signature at offset ", local, ")");
      BPC_CHECK(rd16(d + local + 8) == method, ew, ": bad zip header (local and central compression methods differ)");
      const size_t data_off = size_t(local) + 30 + rd16(d + local + 26) + rd16(d + local + 28);
      BPC_CHECK(data_off <= cd_off, ew, ": bad zip header (local header runs past the data area)");
      BPC_CHECK(csize <= cd_off - data_off, ew, ": entry larger than the file (", csize, " bytes at offset ", data_off,
                ", only ", cd_off - data_off, " bytes before the central directory; file is ", n, " bytes)");
      {
        const size_t end = data_off + csize;
        const auto next = spans.lower_bound(local);
        const bool overlaps = (next != spans.end() && next->first < end) ||
                              (next != spans.begin() && std::prev(next)->second > local);
        BPC_CHECK(!overlaps, ew, ": bad zip file (entry data at ", local, "..", end, " overlaps another entry)");
        spans.emplace(local, end);
      }
      inflated += usize;
      BPC_CHECK(inflated <= max_inflated, ew, ": the archive inflates to more than ", max_inflated,
                " bytes (the limit)");
      std::vector<unsigned char> plain;
      if (method == 0) {
        BPC_CHECK(csize == usize, ew, ": stored entry with compressed size ", csize, " != size ", usize);
        plain.assign(d + data_off, d + data_off + csize);
      } else if (method == 8) {
        BPC_CHECK(std::uint64_t(usize) <= std::uint64_t(csize) * 1032 + 1024, ew, ": claimed size ", usize,
                  " is impossible for ", csize, " deflated bytes");
        plain.resize(usize);
        z_stream zs;
        std::memset(&zs, 0, sizeof zs);
        BPC_CHECK(inflateInit2(&zs, -MAX_WBITS) == Z_OK, ew, ": zlib inflateInit2 failed");
        zs.next_in = const_cast<unsigned char*>(d + data_off);
        zs.avail_in = csize;
        zs.next_out = plain.data();
        zs.avail_out = usize;
        const int rc = inflate(&zs, Z_FINISH);
        const uLong produced = zs.total_out;
        inflateEnd(&zs);
        BPC_CHECK(rc == Z_STREAM_END && produced == usize, ew, ": corrupt deflate data (zlib code ", rc, ", ", produced,
                  " of ", usize, " bytes)");
      } else {
        fail(ew, ": unsupported zip compression method ", method, " (only stored and deflate)");
      }
      const uLong got_crc = crc32(crc32(0L, Z_NULL, 0), plain.data(), static_cast<uInt>(plain.size()));
      BPC_CHECK(got_crc == crc, ew, ": CRC-32 mismatch (corrupt data)");
      BPC_CHECK(fname.size() > 4 && fname.compare(fname.size() - 4, 4, ".npy") == 0, ew, ": not an .npy entry");
      const std::string key = fname.substr(0, fname.size() - 4);
      BPC_CHECK(!arrays_.count(key), ew, ": duplicate entry");
      arrays_.emplace(key, parse_npy(plain.data(), plain.size(), ew));
    }
  }
};

/// Reads a standalone .npy file.
inline NpyArray load_npy(const std::string& path) {
  const std::string buf = read_regular_file(path, kMaxNpzFileBytes, "npy '" + path + "'");
  return parse_npy(reinterpret_cast<const unsigned char*>(buf.data()), buf.size(), "npy '" + path + "'");
}

}  // namespace bpc
