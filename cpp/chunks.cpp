#include "chunks.h"

#include <fcntl.h>
#include <libdeflate.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <thread>

namespace armdb {

uint32_t fletcher32(const uint8_t* data, size_t n) {
  uint32_t s1 = 0, s2 = 0;
  size_t words = n / 2;
  while (words) {
    size_t t = std::min<size_t>(words, 360);   // sums stay below 2^32 for 360 words
    words -= t;
    for (; t; --t, data += 2) {
      s1 += (uint32_t(data[0]) << 8) | data[1];
      s2 += s1;
    }
    s1 = (s1 & 0xffff) + (s1 >> 16);
    s2 = (s2 & 0xffff) + (s2 >> 16);
  }
  if (n % 2) {
    s1 += uint32_t(*data) << 8;
    s2 += s1;
    s1 = (s1 & 0xffff) + (s1 >> 16);
    s2 = (s2 & 0xffff) + (s2 >> 16);
  }
  s1 = (s1 & 0xffff) + (s1 >> 16);
  s2 = (s2 & 0xffff) + (s2 >> 16);
  return (s2 << 16) | s1;
}

uint32_t crc32(const void* data, size_t n) { return libdeflate_crc32(0, data, n); }

bool indptr_ok(const int64_t* ip, size_t n, int64_t n_ids) {
  if (n == 0 || ip[0] != 0 || ip[n - 1] != n_ids) return false;
  bool down = false;      // no early exit: the loop vectorizes
  for (size_t i = 1; i < n; ++i) down |= ip[i] < ip[i - 1];
  return !down;
}

// Calls f(chunk, offset in it, length) for the pieces of the rows [a[i], b[i]) in order; stops
// and returns false as soon as f does.
template <class F>
bool ChunkCache::each_piece(const int64_t* a, const int64_t* b, size_t m, F f) const {
  for (size_t i = 0; i < m; ++i) {
    if (a[i] < 0 || b[i] < a[i] || b[i] > n_) throw std::invalid_argument("ChunkCache: row out of range");
    for (int64_t p = a[i]; p < b[i];) {
      int64_t c = p / chunk_, o = p - c * chunk_, len = std::min(b[i] - p, chunk_ - o);
      if (!f(c, o, len)) return false;
      p += len;
    }
  }
  return true;
}

template <class F>
bool ChunkCache::each_run(const int64_t* a, const int64_t* b, size_t m, F f) const {
  return each_piece(a, b, m, [&](int64_t c, int64_t o, int64_t len) { return f(at(c, o), len); });
}

const uint32_t* ChunkCache::at(int64_t c, int64_t o) const {
  if (!data_[c]) throw std::logic_error("ChunkCache: read from a chunk not loaded");
  return data_[c].get() + o;
}

ChunkCache::ChunkCache(int64_t n, int64_t chunk) : n_(n), chunk_(chunk) {
  if (n < 0 || chunk <= 0) throw std::invalid_argument("ChunkCache: bad sizes");
  data_.resize((n + chunk - 1) / chunk);
}

std::vector<int64_t> ChunkCache::missing(const int64_t* a, const int64_t* b, size_t m) const {
  std::vector<int64_t> out;
  each_piece(a, b, m, [&](int64_t c, int64_t, int64_t) {
    if (!data_[c] && (out.empty() || out.back() != c)) out.push_back(c);
    return true;
  });
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

bool ChunkCache::decode_one(int64_t k, const uint8_t* raw, size_t size, std::vector<uint8_t>& buf,
                            void* inflater, std::string* why) {
  if (size < 5) return *why = "chunk too short", false;
  buf.resize(size_t(chunk_) * 4);
  uint8_t* plain = buf.data();
  size_t body = size - 4;
  uint32_t stored = uint32_t(raw[body]) | uint32_t(raw[body + 1]) << 8 | uint32_t(raw[body + 2]) << 16 |
                    uint32_t(raw[body + 3]) << 24;
  if (fletcher32(raw, body) != stored) return *why = "checksum mismatch", false;
  size_t want = size_t(chunk_) * 4, out = 0;
  auto r = libdeflate_zlib_decompress(static_cast<libdeflate_decompressor*>(inflater), raw, body, plain, want, &out);
  if (r != LIBDEFLATE_SUCCESS || out != want) return *why = "cannot inflate", false;
  // undo the shuffle filter: byte j of element i was stored at j * chunk + i
  std::unique_ptr<uint32_t[]> v(new uint32_t[chunk_]);
  const uint8_t *b0 = plain, *b1 = b0 + chunk_, *b2 = b1 + chunk_, *b3 = b2 + chunk_;
  for (int64_t i = 0; i < chunk_; ++i)    // the dataset is little-endian uint32 (checked in Python)
    v[i] = uint32_t(b0[i]) | uint32_t(b1[i]) << 8 | uint32_t(b2[i]) << 16 | uint32_t(b3[i]) << 24;
  data_[k] = std::move(v);
  return true;
}

std::vector<int64_t> ChunkCache::decode(const std::vector<int64_t>& ks,
                                        const std::vector<std::pair<const uint8_t*, size_t>>& raw, int threads,
                                        std::vector<std::string>* why) {
  if (ks.size() != raw.size()) throw std::invalid_argument("ChunkCache: one stored chunk per index");
  std::vector<int64_t> order(ks);
  std::sort(order.begin(), order.end());
  for (size_t i = 0; i < order.size(); ++i)
    if (order[i] < 0 || order[i] >= n_chunks() || (i && order[i] == order[i - 1]))
      throw std::invalid_argument("ChunkCache: chunk out of range or repeated");   // threads must not share one
  std::vector<std::string> reason(ks.size());
  std::vector<char> ok(ks.size(), 1), was(ks.size());
  for (size_t i = 0; i < ks.size(); ++i) was[i] = bool(data_[ks[i]]);
  // a thread per 8 chunks at most: starting one costs about as much as inflating a chunk
  int t = int(std::max<int64_t>(1, std::min<int64_t>(std::max(threads, 1), (int64_t(ks.size()) + 7) / 8)));
  std::atomic<size_t> next{0};
  auto work = [&] {
    libdeflate_decompressor* d = libdeflate_alloc_decompressor();
    std::vector<uint8_t> buf;
    for (size_t i; (i = next++) < ks.size();) {
      if (!d) {
        ok[i] = 0, reason[i] = "out of memory";
        continue;
      }
      ok[i] = decode_one(ks[i], raw[i].first, raw[i].second, buf, d, &reason[i]);
    }
    if (d) libdeflate_free_decompressor(d);
  };
  std::vector<std::thread> pool;
  for (int i = 1; i < t; ++i) pool.emplace_back(work);
  work();
  for (auto& th : pool) th.join();
  std::vector<int64_t> failed;
  for (size_t i = 0; i < ks.size(); ++i)
    if (!ok[i]) {
      failed.push_back(ks[i]);
      if (why) why->push_back(reason[i]);
    } else if (!was[i]) {
      ++n_loaded_;
    }
  return failed;
}

void ChunkCache::put(int64_t k, const uint32_t* v, int64_t len) {
  if (k < 0 || k >= n_chunks()) throw std::invalid_argument("ChunkCache: chunk out of range");
  if (len != std::min(chunk_, n_ - k * chunk_)) throw std::invalid_argument("ChunkCache: wrong chunk length");
  std::unique_ptr<uint32_t[]> p(new uint32_t[chunk_]);
  std::memcpy(p.get(), v, size_t(len) * 4);
  std::fill(p.get() + len, p.get() + chunk_, 0u);
  if (!data_[k]) ++n_loaded_;
  data_[k] = std::move(p);
}

void ChunkCache::retain(const int64_t* a, const int64_t* b, size_t m) {
  std::vector<char> keep(data_.size(), 0);
  each_piece(a, b, m, [&](int64_t c, int64_t, int64_t) {
    keep[c] = 1;
    return true;
  });
  for (size_t k = 0; k < data_.size(); ++k)
    if (data_[k] && !keep[k]) {
      data_[k].reset();
      --n_loaded_;
    }
}

std::vector<int64_t> ChunkCache::loaded() const {
  std::vector<int64_t> out;
  for (int64_t k = 0; k < n_chunks(); ++k)
    if (data_[k]) out.push_back(k);
  return out;
}

template <class S>
void RowOps<S>::gather(const int64_t* a, const int64_t* b, size_t m, uint32_t* out) const {
  self().each_run(a, b, m, [&](const uint32_t* v, int64_t len) {
    std::memcpy(out, v, size_t(len) * 4);
    out += len;
    return true;
  });
}

namespace {

// One row's ids v[0..len) marked into out (a byte each); false (out partly set) when an id
// is n_ids or more. The largest id is checked first, so that the marking loop has no branch.
bool mark_run(const uint32_t* v, int64_t len, uint8_t* out, uint64_t n_ids) {
  uint32_t top = 0;
  for (int64_t j = 0; j < len; ++j) top = std::max(top, v[j]);
  if (len > 0 && top >= n_ids) return false;
  for (int64_t j = 0; j < len; ++j) out[v[j]] = 1;
  return true;
}

// Marks of ids span bytes each, gathered per id first: rows repeat ids (a (q1,q2,q3) point's
// links meet many of an obstacle's voxels), and each id's span is set once, by finish().
struct SpanMarks {
  uint8_t* out;
  uint64_t n_ids;
  int64_t span;
  std::vector<uint8_t> hit;
  SpanMarks(uint8_t* o, uint64_t n, int64_t s) : out(o), n_ids(n), span(s), hit(s > 1 ? n : 0, 0) {}
  bool run(const uint32_t* v, int64_t len) {
    return mark_run(v, len, span == 1 ? out : hit.data(), n_ids);
  }
  void finish() {
    for (uint64_t i = 0; i < hit.size(); ++i)
      if (hit[i]) std::memset(out + int64_t(i) * span, 1, size_t(span));
  }
};

}  // namespace

template <class S>
bool RowOps<S>::mark(const int64_t* a, const int64_t* b, size_t m, uint8_t* out, int64_t n_out, int64_t span) const {
  if (span <= 0) throw std::invalid_argument("mark: span must be positive");
  SpanMarks marks(out, uint64_t(n_out / span), span);
  if (!self().each_run(a, b, m, [&](const uint32_t* v, int64_t len) { return marks.run(v, len); })) return false;
  marks.finish();
  return true;
}

template <class S>
bool RowOps<S>::count(const int64_t* a, const int64_t* b, size_t m, int delta, bool layer23, CountState& s) const {
  if (s.span <= 0 || s.n45 != s.n23 * s.span) throw std::invalid_argument("count: inconsistent count sizes");
  const uint64_t n = uint64_t(layer23 ? s.n23 : s.n45);
  return self().each_run(a, b, m, [&](const uint32_t* v, int64_t len) {
    for (int64_t j = 0; j < len; ++j) {
      const uint32_t id = v[j];
      if (id >= n) return false;
      if (!layer23) {
        s.c45[id] += delta;
        s.blocked[id] = s.c45[id] > 0 || s.c23[id / s.span] > 0 || s.scqd[id];
        continue;
      }
      const bool was = s.c23[id] > 0;
      s.c23[id] += delta;
      if (was == (s.c23[id] > 0)) continue;
      for (int64_t x = int64_t(id) * s.span, e = x + s.span; x < e; ++x)
        s.blocked[x] = !was || s.c45[x] > 0 || s.scqd[x];
    }
    return true;
  });
}

MappedRows::MappedRows(const std::string& path, int64_t offset, int64_t n, std::vector<uint32_t> crcs,
                       int64_t block)
    : n_(n), block_(block), crcs_(std::move(crcs)) {
  if (n <= 0 || offset < 0 || offset % 4) throw std::invalid_argument("MappedRows: bad offset or size");
  if (block <= 0 || int64_t(crcs_.size()) != (n + block - 1) / block)
    throw std::invalid_argument("MappedRows: one CRC-32 per block of ids is needed");
  checked_.assign(crcs_.size(), 0);
  if (n > (INT64_MAX - offset) / 4) throw std::invalid_argument("MappedRows: bad offset or size");
  const FileMap m = map_file(path, offset, n * 4, false, "MappedRows");
#ifdef MADV_HUGEPAGE
  // where the file is not in the page cache (its pages reclaimed), faults read it back in
  // 2 MiB folios, and a later fault maps one with one entry; no effect on pages cached
  // already. Advice only: its failure changes nothing.
  ::madvise(m.base, m.len, MADV_HUGEPAGE);
#endif
  map_ = m.base;
  map_len_ = m.len;
  ids_ = reinterpret_cast<const uint32_t*>(m.data);
}

FileMap map_file(const std::string& path, int64_t offset, int64_t n, bool populate, const std::string& what) {
  if (n <= 0 || offset < 0) throw std::invalid_argument(what + ": bad offset or size");
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error("cannot open " + path + " (" + std::strerror(errno) + ")");
  struct stat st;
  const bool sized = ::fstat(fd, &st) == 0;
  if (!sized || offset > int64_t(st.st_size) || n > int64_t(st.st_size) - offset) {
    ::close(fd);
    throw std::invalid_argument(what + (sized ? ": the dataset's bytes lie past the end of the file"
                                              : ": cannot stat the file"));
  }
  const int64_t page = ::sysconf(_SC_PAGESIZE), start = offset / page * page;
  FileMap m;
  m.len = size_t(offset + n - start);
  int flags = MAP_SHARED;
#ifdef MAP_POPULATE
  if (populate) flags |= MAP_POPULATE;
#endif
  void* p = ::mmap(nullptr, m.len, PROT_READ, flags, fd, off_t(start));
  const int err = errno;
  ::close(fd);                  // the map keeps the file
  if (p == MAP_FAILED) throw std::runtime_error(std::string("cannot map ") + path + " (" + std::strerror(err) + ")");
  m.base = p;
  m.data = static_cast<const char*>(p) + (offset - start);
  return m;
}

MappedRows::~MappedRows() { close(); }

void MappedRows::close() {
  if (map_) ::munmap(map_, map_len_);
  map_ = nullptr;
  ids_ = nullptr;
}

template <class F>
bool MappedRows::each_run(const int64_t* a, const int64_t* b, size_t m, F f) const {
  if (!ids_) throw std::logic_error("MappedRows: read after close");
  for (size_t i = 0; i < m; ++i) {
    if (a[i] < 0 || b[i] < a[i] || b[i] > n_) throw std::invalid_argument("MappedRows: row out of range");
    if (b[i] == a[i]) continue;
    for (int64_t k = a[i] / block_; k <= (b[i] - 1) / block_; ++k)
      if (!checked_[size_t(k)]) throw std::logic_error("MappedRows: read from a block not checked");
    if (!f(ids_ + a[i], b[i] - a[i])) return false;
  }
  return true;
}

bool MappedRows::check_block(int64_t k) const {
  if (checked_[size_t(k)]) return true;
  const int64_t len = std::min(block_, n_ - k * block_);
  if (libdeflate_crc32(0, ids_ + k * block_, size_t(len) * 4) != crcs_[size_t(k)]) return false;
  checked_[size_t(k)] = 1;
  return true;
}

std::vector<int64_t> MappedRows::missing(const int64_t* a, const int64_t* b, size_t m) const {
  if (!ids_) throw std::logic_error("MappedRows: read after close");
  std::vector<int64_t> bad;
  for (size_t i = 0; i < m; ++i) {
    if (a[i] < 0 || b[i] < a[i] || b[i] > n_) throw std::invalid_argument("MappedRows: row out of range");
    if (b[i] == a[i]) continue;
    for (int64_t k = a[i] / block_; k <= (b[i] - 1) / block_; ++k)
      if (!check_block(k)) bad.push_back(k);
  }
  std::sort(bad.begin(), bad.end());
  bad.erase(std::unique(bad.begin(), bad.end()), bad.end());
  return bad;
}

int64_t MappedRows::check_and_mark(const int64_t* a, const int64_t* b, size_t m, uint8_t* out, int64_t n_out,
                                   int64_t span) const {
  if (!ids_) throw std::logic_error("MappedRows: read after close");
  if (span <= 0) throw std::invalid_argument("mark: span must be positive");
  SpanMarks marks(out, uint64_t(n_out / span), span);
  for (size_t i = 0; i < m; ++i) {
    if (a[i] < 0 || b[i] < a[i] || b[i] > n_) throw std::invalid_argument("MappedRows: row out of range");
    if (b[i] == a[i]) continue;
    for (int64_t k = a[i] / block_; k <= (b[i] - 1) / block_; ++k)
      if (!check_block(k)) return 1 + k;
    if (!marks.run(ids_ + a[i], b[i] - a[i])) return -1;
  }
  marks.finish();
  return 0;
}

template class RowOps<ChunkCache>;
template class RowOps<MappedRows>;

}  // namespace armdb
