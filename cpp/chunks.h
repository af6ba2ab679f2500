// Decoded chunks of one 1-D uint32 HDF5 dataset, kept for later reads. Chunks written with
// the filters shuffle, deflate and fletcher32 (store.py's _put) are decoded here from their
// stored bytes (h5py's read_direct_chunk), on several threads and with libdeflate; libhdf5's
// own reads cost more in per-hyperslab, per-chunk bookkeeping than in inflating. Chunks can
// also be handed in decoded (libhdf5's reads, for chunks this decoder does not take).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace armdb {

// HDF5's Fletcher-32 of n bytes (16-bit big-endian words; an odd last byte is the high byte).
uint32_t fletcher32(const uint8_t* data, size_t n);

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

class ChunkCache {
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
  // The rows' elements, concatenated; every chunk they touch must be decoded.
  void gather(const int64_t* a, const int64_t* b, size_t m, uint32_t* out) const;
  std::vector<int64_t> loaded() const;
  // Set out[id * span, id * span + span) to 1 for every element id of the rows [a[i], b[i]);
  // every chunk they touch must be decoded. False (out partly set) if an id is out of range.
  bool mark(const int64_t* a, const int64_t* b, size_t m, uint8_t* out, int64_t n_out, int64_t span) const;
  // Add delta to the counts of every id of the rows [a[i], b[i]) (layer23: s.c23, else
  // s.c45) and bring s.blocked up to date where a count changed; every chunk they touch
  // must be decoded. False (counts partly updated) if an id is out of range.
  bool count(const int64_t* a, const int64_t* b, size_t m, int delta, bool layer23, CountState& s) const;
  // Bytes held by decoded chunks.
  int64_t nbytes() const { return n_loaded_ * chunk_ * 4; }
  // Drop every decoded chunk except those the rows [a[i], b[i]) touch.
  void retain(const int64_t* a, const int64_t* b, size_t m);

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

}  // namespace armdb
