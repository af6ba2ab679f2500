// The database reader's stores of one 1-D uint32 HDF5 dataset (a layer's ids), both with
// the row operations of RowOps:
// - ChunkCache: decoded chunks, kept for later reads. Chunks written with the filters
//   shuffle, deflate and fletcher32 (store.py's _put) are decoded here from their stored
//   bytes (h5py's read_direct_chunk), on several threads and with libdeflate; libhdf5's own
//   reads cost more in per-hyperslab, per-chunk bookkeeping than in inflating. Chunks can
//   also be handed in decoded (libhdf5's reads, for chunks this decoder does not take).
// - MappedRows: a contiguous, unfiltered little-endian dataset (storage "plain") read in
//   place from a read-only memory map of the file: no copy, no decode.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace armdb {

// HDF5's Fletcher-32 of n bytes (16-bit big-endian words; an odd last byte is the high byte).
uint32_t fletcher32(const uint8_t* data, size_t n);

// zlib's CRC-32 of n bytes (libdeflate's).
uint32_t crc32(const void* data, size_t n);

// Whether ip[0..n) is the index of a CSR over n_ids elements: n > 0, ip[0] == 0,
// ip[n - 1] == n_ids and no entry below the one before it.
bool indptr_ok(const int64_t* ip, size_t n, int64_t n_ids);

// A read-only map of the n bytes at byte `offset` of the file at `path`: munmap(base, len)
// releases it; data is the bytes' address. The map starts at the page holding offset;
// populate: the pages are read in now (they are about to be read whole). The descriptor is
// closed before returning (the map keeps the file; as for MappedRows, a file truncated in
// place while mapped would fault on reading). std::invalid_argument if the bytes are not
// within the file, std::runtime_error if it cannot be opened, sized or mapped; `what`
// begins the messages.
struct FileMap {
  void* base = nullptr;
  size_t len = 0;
  const char* data = nullptr;
};
FileMap map_file(const std::string& path, int64_t offset, int64_t n, bool populate, const std::string& what);

// Per-configuration counts of an open database's incremental extraction: c45[x] counts the
// occupied voxels whose layer45 row holds full-grid id x, c23[y] those whose layer23 row
// holds (q1,q2,q3) id y; blocked[x] = c45[x] > 0 || c23[x / span] > 0 || scqd[x].
struct CountState {
  int32_t* c45;
  int64_t n45;
  int32_t* c23;
  int64_t n23;
  int64_t span;          // full-grid ids per (q1,q2,q3) id
  const uint8_t* scqd;   // n45
  uint8_t* blocked;      // n45
};

// The operations on rows [a[i], b[i]) of ids, for a store S providing
// each_run(a, b, m, f): f(const uint32_t* ids, int64_t len) over the rows' runs in order,
// stopping (false) when f returns false; std::invalid_argument for a row out of range.
template <class S>
class RowOps {
 public:
  // The rows' elements, concatenated.
  void gather(const int64_t* a, const int64_t* b, size_t m, uint32_t* out) const;
  // Set out[id * span, id * span + span) to 1 for every element id of the rows. False (out
  // partly set) if an id is out of range.
  bool mark(const int64_t* a, const int64_t* b, size_t m, uint8_t* out, int64_t n_out, int64_t span) const;
  // Add delta to the counts of every id of the rows (layer23: s.c23, else s.c45) and bring
  // s.blocked up to date where a count changed. False (counts partly updated) if an id is
  // out of range.
  bool count(const int64_t* a, const int64_t* b, size_t m, int delta, bool layer23, CountState& s) const;

 private:
  const S& self() const { return static_cast<const S&>(*this); }
};

// Every chunk the rows of a RowOps call touch must be decoded.
class ChunkCache : public RowOps<ChunkCache> {
 public:
  // n: the dataset's elements; chunk: elements per chunk.
  ChunkCache(int64_t n, int64_t chunk);

  int64_t n_chunks() const { return int64_t(data_.size()); }
  int64_t chunk() const { return chunk_; }
  // Chunks holding some element of the rows [a[i], b[i]) that are not decoded yet (ascending).
  std::vector<int64_t> missing(const int64_t* a, const int64_t* b, size_t m) const;
  // Decode chunks ks[i] from their stored bytes raw[i] on up to `threads` threads. Returns
  // the chunks that failed (checksum, inflate), each with its reason in `why`.
  std::vector<int64_t> decode(const std::vector<int64_t>& ks, const std::vector<std::pair<const uint8_t*, size_t>>& raw,
                              int threads, std::vector<std::string>* why);
  // Chunk k decoded elsewhere: `len` elements (a whole chunk, or what is left of the dataset).
  void put(int64_t k, const uint32_t* v, int64_t len);
  std::vector<int64_t> loaded() const;
  // Bytes held by decoded chunks.
  int64_t nbytes() const { return n_loaded_ * chunk_ * 4; }
  // Drop every decoded chunk except those the rows [a[i], b[i]) touch.
  void retain(const int64_t* a, const int64_t* b, size_t m);
  template <class F>
  bool each_run(const int64_t* a, const int64_t* b, size_t m, F f) const;

 private:
  bool decode_one(int64_t k, const uint8_t* raw, size_t size, std::vector<uint8_t>& buf, void* inflater,
                  std::string* why);
  template <class F>
  bool each_piece(const int64_t* a, const int64_t* b, size_t m, F f) const;
  const uint32_t* at(int64_t c, int64_t o) const;   // element o of decoded chunk c
  int64_t n_, chunk_;
  std::vector<std::unique_ptr<uint32_t[]>> data_;
  int64_t n_loaded_ = 0;
};

// The map is read-only. A file replaced by rename (armdb writes files so) leaves the map on
// the old file; one truncated in place while mapped would fault (SIGBUS) on reading.
// Every block of `block` ids has a CRC-32 (zlib's), checked the first time a row touches
// it (``missing``); rows are read from checked blocks only.
class MappedRows : public RowOps<MappedRows> {
 public:
  // n little-endian uint32 at byte `offset` (a multiple of 4) of the file at `path`, and
  // crcs: one per block of `block` ids. std::invalid_argument if the range is not within
  // the file or the crcs do not fit it, std::runtime_error if the file cannot be opened or
  // mapped; the file descriptor is closed before returning.
  MappedRows(const std::string& path, int64_t offset, int64_t n, std::vector<uint32_t> crcs, int64_t block);
  ~MappedRows();
  MappedRows(const MappedRows&) = delete;
  MappedRows& operator=(const MappedRows&) = delete;
  // Unmap (idempotent); a later read throws std::logic_error.
  void close();
  bool closed() const { return map_ == nullptr; }
  // The interface of ChunkCache: every row is in memory; "missing" are the blocks the rows
  // touch whose CRC-32 does not match (each block checked once, on its first touch) ...
  std::vector<int64_t> missing(const int64_t* a, const int64_t* b, size_t m) const;
  // ... and no decoded bytes are held (the rows are the page cache's).
  int64_t nbytes() const { return 0; }
  // missing() and mark() row by row: each row's unchecked blocks checked, then the row
  // marked while its bytes are in the cache. 0 when done; else (out partly set) 1 + the
  // first block that fails its CRC-32, or -1 when an id is out of range.
  int64_t check_and_mark(const int64_t* a, const int64_t* b, size_t m, uint8_t* out, int64_t n_out,
                         int64_t span) const;
  template <class F>
  bool each_run(const int64_t* a, const int64_t* b, size_t m, F f) const;

 private:
  int64_t n_, block_;
  std::vector<uint32_t> crcs_;
  mutable std::vector<uint8_t> checked_;   // per block; set by missing() (with the GIL held)
  // Block k's ids against its CRC-32, once: true when it is (or was) found intact.
  bool check_block(int64_t k) const;
  void* map_ = nullptr;
  size_t map_len_ = 0;
  const uint32_t* ids_ = nullptr;
};

}  // namespace armdb
