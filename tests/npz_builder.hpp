// tests/npz_builder.hpp - builds .npy images and zip archives in memory, so tests can craft malformed files.
#pragma once

#include <zlib.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace bpc::test {

using Bytes = std::vector<unsigned char>;

/// An .npy image: header dict built from `descr`, `fortran` and `shape` ("(2, 3)"), followed by `nbytes`
/// bytes of payload (0, 1, 2, ... mod 256). `version` 1 uses a 2-byte header length, 2 and 3 four bytes.
inline Bytes npy_bytes(const std::string& descr, bool fortran, const std::string& shape, size_t nbytes,
                       int version = 1) {
  std::string h = "{'descr': '" + descr + "', 'fortran_order': " + (fortran ? "True" : "False") +
                  ", 'shape': " + shape + ", }";
  const size_t pre = version == 1 ? 10 : 12;
  while ((pre + h.size() + 1) % 64) h += ' ';
  h += '\n';
  Bytes b = {0x93, 'N', 'U', 'M', 'P', 'Y', static_cast<unsigned char>(version), 0};
  const size_t n = h.size();
  b.push_back(n & 0xFF);
  b.push_back((n >> 8) & 0xFF);
  if (version != 1) {
    b.push_back((n >> 16) & 0xFF);
    b.push_back((n >> 24) & 0xFF);
  }
  b.insert(b.end(), h.begin(), h.end());
  for (size_t i = 0; i < nbytes; ++i) b.push_back(static_cast<unsigned char>(i));
  return b;
}

/// An .npy image of float32 values with the given shape string.
inline Bytes npy_f32(const std::vector<float>& v, const std::string& shape) {
  Bytes b = npy_bytes("<f4", false, shape, 0);
  const size_t at = b.size();
  b.resize(at + 4 * v.size());
  if (!v.empty()) std::memcpy(b.data() + at, v.data(), 4 * v.size());
  return b;
}

/// One archive member.
struct ZipEntry {
  std::string name;  ///< e.g. "weight.npy"
  Bytes data;        ///< uncompressed content
  bool deflate = false;
};

/// Offsets of the pieces of a built archive (for targeted corruption).
struct ZipLayout {
  std::vector<size_t> local;  ///< local header offsets
  std::vector<size_t> cd;     ///< central directory record offsets
  size_t eocd = 0;
};

inline void put16(Bytes& b, unsigned v) {
  b.push_back(v & 0xFF);
  b.push_back((v >> 8) & 0xFF);
}
inline void put32(Bytes& b, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b.push_back((v >> (8 * i)) & 0xFF);
}
inline void set32(Bytes& b, size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + i] = (v >> (8 * i)) & 0xFF;
}
inline void set16(Bytes& b, size_t at, unsigned v) {
  b[at] = v & 0xFF;
  b[at + 1] = (v >> 8) & 0xFF;
}

/// A zip archive with the entries (stored or raw deflate), correct CRCs, central directory and end record.
inline Bytes make_zip(const std::vector<ZipEntry>& entries, ZipLayout* layout = nullptr) {
  Bytes z;
  struct Rec { std::uint32_t crc, csize, usize, off; unsigned method; };
  std::vector<Rec> recs;
  ZipLayout lay;
  for (const auto& e : entries) {
    Bytes payload = e.data;
    if (e.deflate) {
      z_stream s;
      std::memset(&s, 0, sizeof s);
      deflateInit2(&s, 6, Z_DEFLATED, -MAX_WBITS, 8, Z_DEFAULT_STRATEGY);
      payload.resize(deflateBound(&s, e.data.size()));
      s.next_in = const_cast<unsigned char*>(e.data.data());
      s.avail_in = static_cast<uInt>(e.data.size());
      s.next_out = payload.data();
      s.avail_out = static_cast<uInt>(payload.size());
      deflate(&s, Z_FINISH);
      payload.resize(s.total_out);
      deflateEnd(&s);
    }
    Rec r{static_cast<std::uint32_t>(crc32(0L, e.data.data(), static_cast<uInt>(e.data.size()))),
          static_cast<std::uint32_t>(payload.size()), static_cast<std::uint32_t>(e.data.size()),
          static_cast<std::uint32_t>(z.size()), e.deflate ? 8u : 0u};
    lay.local.push_back(z.size());
    put32(z, 0x04034b50u); put16(z, 20); put16(z, 0); put16(z, r.method); put16(z, 0); put16(z, 0);
    put32(z, r.crc); put32(z, r.csize); put32(z, r.usize); put16(z, static_cast<unsigned>(e.name.size())); put16(z, 0);
    z.insert(z.end(), e.name.begin(), e.name.end());
    z.insert(z.end(), payload.begin(), payload.end());
    recs.push_back(r);
  }
  const size_t cd_off = z.size();
  for (size_t i = 0; i < entries.size(); ++i) {
    const auto& r = recs[i];
    lay.cd.push_back(z.size());
    put32(z, 0x02014b50u); put16(z, 20); put16(z, 20); put16(z, 0); put16(z, r.method); put16(z, 0); put16(z, 0);
    put32(z, r.crc); put32(z, r.csize); put32(z, r.usize); put16(z, static_cast<unsigned>(entries[i].name.size()));
    put16(z, 0); put16(z, 0); put16(z, 0); put16(z, 0); put32(z, 0); put32(z, r.off);
    z.insert(z.end(), entries[i].name.begin(), entries[i].name.end());
  }
  const size_t cd_size = z.size() - cd_off;
  lay.eocd = z.size();
  put32(z, 0x06054b50u); put16(z, 0); put16(z, 0); put16(z, static_cast<unsigned>(entries.size()));
  put16(z, static_cast<unsigned>(entries.size())); put32(z, static_cast<std::uint32_t>(cd_size));
  put32(z, static_cast<std::uint32_t>(cd_off)); put16(z, 0);
  if (layout) *layout = lay;
  return z;
}

}  // namespace bpc::test
