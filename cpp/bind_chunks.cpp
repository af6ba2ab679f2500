// armdb._core bindings: the database reader's row stores (the decoded-chunk cache, the mapped
// plain dataset; the same row operations on both), a mapped indptr and its checks, CRC-32
// and Fletcher-32.
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <cstdint>
#include <thread>
#include <vector>

#include "bind.h"
#include "bind_common.h"
#include "builder.h"
#include "chunks.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

constexpr int64_t kMarkPerThread = int64_t(1) << 17;   // ids a mark_groups thread gets at least

// Row bounds [a[i], b[i]) for ChunkCache: two 1-D arrays of one length.
void check_rows(const Arr<int64_t>& a, const Arr<int64_t>& b) {
  if (a.ndim() != 1 || b.ndim() != 1 || a.size() != b.size()) throw std::invalid_argument("a, b: 1-D, same length");
}

// The row operations every store has (RowOps, plus missing and nbytes), bound alike.
template <class C>
void bind_row_ops(py::class_<C>& cls) {
  cls.def("missing", [](const C& c, Arr<int64_t> a, Arr<int64_t> b) {
        check_rows(a, b);
        return to_numpy(c.missing(a.data(), b.data(), size_t(a.size())));
      }, "Chunks the rows [a, b) touch that are not in memory yet (ascending).")
      .def_property_readonly("nbytes", &C::nbytes, "Bytes of decoded chunks held.")
      .def("gather", [](const C& c, Arr<int64_t> a, Arr<int64_t> b) {
        check_rows(a, b);
        int64_t total = 0;
        for (py::ssize_t i = 0; i < a.size(); ++i) total += std::max<int64_t>(0, b.data()[i] - a.data()[i]);
        py::array_t<uint32_t> out(total);
        c.gather(a.data(), b.data(), size_t(a.size()), out.mutable_data());
        return out;
      }, "The rows' elements [a[i], b[i]), concatenated.")
      .def("mark", [](const C& c, Arr<int64_t> a, Arr<int64_t> b, py::array out, int64_t span) {
        check_rows(a, b);
        if (!out.dtype().is(py::dtype::of<bool>()) || !(out.flags() & py::array::c_style) || !out.writeable())
          throw std::invalid_argument("out: a writeable C-contiguous bool array");
        auto* o = static_cast<uint8_t*>(out.mutable_data());
        py::gil_scoped_release nogil;
        return c.mark(a.data(), b.data(), size_t(a.size()), o, int64_t(out.size()), span);
      }, py::arg("a"), py::arg("b"), py::arg("out"), py::arg("span") = 1,
      "Set out[id*span : id*span+span] for every id of the rows [a, b); False if an id is out of range.")
      .def("count", [](const C& c, Arr<int64_t> a, Arr<int64_t> b, int delta, bool layer23,
                       py::array c45, py::array c23, py::array scqd, py::array blocked) {
        check_rows(a, b);
        auto want = [](const py::array& x, bool i32, const char* what) {
          const bool ok = i32 ? x.dtype().is(py::dtype::of<int32_t>()) : x.dtype().is(py::dtype::of<bool>());
          if (!ok || !(x.flags() & py::array::c_style)) throw std::invalid_argument(std::string(what) + ": wrong type");
        };
        want(c45, true, "c45");
        want(c23, true, "c23");
        want(scqd, false, "scqd");
        want(blocked, false, "blocked");
        if (!c45.writeable() || !c23.writeable() || !blocked.writeable()) throw std::invalid_argument("counts: read-only");
        const int64_t n45 = int64_t(c45.size()), n23 = int64_t(c23.size());
        if (n23 == 0 || int64_t(scqd.size()) != n45 || int64_t(blocked.size()) != n45 || n45 % n23)
          throw std::invalid_argument("counts: inconsistent sizes");
        CountState s{static_cast<int32_t*>(c45.mutable_data()), n45, static_cast<int32_t*>(c23.mutable_data()), n23,
                     n45 / n23, static_cast<const uint8_t*>(scqd.data()), static_cast<uint8_t*>(blocked.mutable_data())};
        py::gil_scoped_release nogil;
        return c.count(a.data(), b.data(), size_t(a.size()), delta, layer23, s);
      }, py::arg("a"), py::arg("b"), py::arg("delta"), py::arg("layer23"), py::arg("c45"), py::arg("c23"),
      py::arg("scqd"), py::arg("blocked"),
      "Add delta to the per-configuration counts of the rows [a, b) (layer23: c23, else c45) and update blocked "
      "= c45 > 0 | c23 > 0 (over each span) | scqd where a count changed; False if an id is out of range.")
      .def("mark_groups", [](const C& c, Arr<int64_t> a, Arr<int64_t> b, Arr<int64_t> groups, py::array out,
                             int64_t span, int threads) {
        check_rows(a, b);
        if (!out.dtype().is(py::dtype::of<bool>()) || !(out.flags() & py::array::c_style) || !out.writeable() ||
            out.ndim() < 1)
          throw std::invalid_argument("out: a writeable C-contiguous bool array");
        const int64_t n = out.shape(0), stride = n ? int64_t(out.size()) / n : 0;
        if (groups.ndim() != 1 || groups.size() != n + 1 || groups.at(0) != 0 || groups.at(n) != a.size())
          throw std::invalid_argument("groups: n + 1 row offsets from 0 to len(a), n = len(out)");
        for (int64_t g = 0; g < n; ++g)
          if (groups.at(g + 1) < groups.at(g)) throw std::invalid_argument("groups: not ascending");
        auto* o = static_cast<uint8_t*>(out.mutable_data());
        const int64_t *A = a.data(), *Bd = b.data(), *G = groups.data();
        py::gil_scoped_release nogil;
        std::vector<int64_t> cum(size_t(n) + 1, 0);      // elements of the groups before g
        for (int64_t g = 0; g < n; ++g) {
          int64_t e = 0;
          for (int64_t i = G[g]; i < G[g + 1]; ++i) e += std::max<int64_t>(0, Bd[i] - A[i]);
          cum[g + 1] = cum[g] + e;
        }
        const int64_t total = cum[n];
        const int t = int(std::clamp<int64_t>(std::min<int64_t>(threads, total / kMarkPerThread), 1, std::max<int64_t>(n, 1)));
        std::atomic<bool> ok{true};
        // thread k marks the non-empty groups whose first element falls in its share of the
        // elements; each group writes its own out[g] only
        auto run = [&](int k) {
          const int64_t lo = total * k / t, hi = total * (k + 1) / t;
          for (int64_t g = 0; g < n && ok; ++g)
            if (cum[g + 1] > cum[g] && cum[g] >= lo && cum[g] < hi &&
                !c.mark(A + G[g], Bd + G[g], size_t(G[g + 1] - G[g]), o + g * stride, stride, span))
              ok = false;
        };
        std::vector<std::thread> pool;
        for (int k = 1; k < t; ++k) pool.emplace_back(run, k);
        run(0);
        for (auto& th : pool) th.join();
        return bool(ok);
      }, py::arg("a"), py::arg("b"), py::arg("groups"), py::arg("out"), py::arg("span") = 1, py::arg("threads") = 1,
      "mark() per group: the rows [groups[g], groups[g + 1]) into out[g], the groups shared among up to "
      "`threads` threads (one per 2^17 ids at most); False if an id is out of range.");
}

void check_bool(const py::array& a, const char* name, bool writeable = true) {
  if (!a.dtype().is(py::dtype::of<bool>()) || !(a.flags() & py::array::c_style) || (writeable && !a.writeable()))
    throw std::invalid_argument(std::string(name) + (writeable ? ": a writeable" : ": a") + " C-contiguous bool array");
}

// A copy of the C-contiguous array a. Where the allocator hands out fresh memory (its first
// whole page not resident: a fresh process's first grid, 0.55 MB at step 20), the copy goes
// to 2 MiB-aligned memory advised for transparent huge pages instead: one page fault, not
// one per 4 KiB page. Memory the allocator reuses is resident, and is used as it is.
py::array grid_copy(const py::array& a) {
  py::array out(a.dtype(), std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim()));
  const size_t n = size_t(a.nbytes());
  const uintptr_t page = uintptr_t(::sysconf(_SC_PAGESIZE)), at = reinterpret_cast<uintptr_t>(out.mutable_data());
  const uintptr_t lo = (at + page - 1) / page * page;
  unsigned char resident = 1;
  constexpr size_t kHuge = size_t(1) << 21;
  if (n >= kHuge / 4 && ::mincore(reinterpret_cast<void*>(lo), page, &resident) == 0 && !(resident & 1)) {
    const size_t len = (n + kHuge - 1) / kHuge * kHuge;
    if (void* p = std::aligned_alloc(kHuge, len)) {
#ifdef MADV_HUGEPAGE
      ::madvise(p, len, MADV_HUGEPAGE);     // advice only: without it, ordinary pages
#endif
      py::capsule owner(p, [](void* q) { std::free(q); });
      out = py::array(a.dtype(), std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim()), p, owner);
    }
  }
  std::memcpy(out.mutable_data(), a.data(), n);
  return out;
}

// Both mapped layers' rows of m voxels marked into out (n_out bytes): layer45's ids one by
// one, layer23's over span23 each, each block checked by its CRC-32 on first touch (with
// the GIL held: the blocks' checked flags). (-1, -1) when done; (layer, block) when a block
// fails its CRC-32, (layer, -1) when an id lies beyond out.
std::pair<int, int64_t> mark_layers(const MappedRows& r45, const MappedRows& r23, const Arr<int64_t>& ip45,
                                    const Arr<int64_t>& ip23, const int64_t* voxels, size_t m, uint8_t* out,
                                    int64_t n_out, int64_t span23) {
  if (ip45.ndim() != 1 || ip23.ndim() != 1) throw std::invalid_argument("indptrs: 1-D");
  std::vector<int64_t> a(m), b(m);
  const MappedRows* rows[2] = {&r45, &r23};
  const Arr<int64_t>* ips[2] = {&ip45, &ip23};
  const int64_t spans[2] = {1, span23};
  for (int l = 0; l < 2; ++l) {
    const int64_t* ip = ips[l]->data();
    const int64_t n_rows = int64_t(ips[l]->size()) - 1;
    for (size_t i = 0; i < m; ++i) {
      const int64_t v = voxels[i];
      if (v < 0 || v >= n_rows) throw std::invalid_argument("mark_mapped: a voxel beyond the indptr");
      a[i] = ip[v];
      b[i] = ip[v + 1];
    }
    const int64_t r = rows[l]->check_and_mark(a.data(), b.data(), m, out, n_out, spans[l]);
    if (r) return {l, r > 0 ? r - 1 : -1};
  }
  return {-1, -1};
}

}  // namespace

void bind_chunks(py::module_& m) {
  py::class_<ChunkCache> cache(m, "ChunkCache",
                               "Decoded chunks of a 1-D uint32 dataset, kept; decodes chunks stored with the "
                               "filters shuffle, deflate, fletcher32.");
  cache.def(py::init<int64_t, int64_t>(), py::arg("n"), py::arg("chunk"))
      .def_property_readonly("n_chunks", &ChunkCache::n_chunks)
      .def_property_readonly("chunk", &ChunkCache::chunk)
      .def("decode", [](ChunkCache& c, std::vector<int64_t> ks, std::vector<py::bytes> raws, int threads) {
        std::vector<std::pair<const uint8_t*, size_t>> raw;
        for (auto& b : raws) {          // raws keeps the bytes alive while the GIL is released
          char* p;
          Py_ssize_t n;
          if (PyBytes_AsStringAndSize(b.ptr(), &p, &n) != 0) throw py::error_already_set();
          raw.emplace_back(reinterpret_cast<const uint8_t*>(p), size_t(n));
        }
        std::vector<std::string> why;
        std::vector<int64_t> failed;
        {
          py::gil_scoped_release nogil;
          failed = c.decode(ks, raw, threads, &why);
        }
        return py::make_tuple(to_numpy(std::move(failed)), why);
      }, py::arg("chunks"), py::arg("raw"), py::arg("threads") = 2,
      "Decode chunks from their stored bytes; returns (failed chunks, reasons).")
      .def("put", [](ChunkCache& c, int64_t k, Arr<uint32_t> v) {
        if (v.ndim() != 1) throw std::invalid_argument("v: 1-D");
        c.put(k, v.data(), v.size());
      }, "Chunk k, decoded elsewhere (libhdf5).")
      .def("loaded", [](const ChunkCache& c) { return to_numpy(c.loaded()); })
      .def("retain", [](ChunkCache& c, Arr<int64_t> a, Arr<int64_t> b) {
        check_rows(a, b);
        c.retain(a.data(), b.data(), size_t(a.size()));
      }, "Drop the decoded chunks the rows [a, b) do not touch.");
  bind_row_ops(cache);
  py::class_<MappedRows> mapped(m, "MappedRows",
                                "A contiguous, unfiltered little-endian uint32 dataset read in place from a "
                                "read-only memory map of its file, each block checked by its CRC-32 on first touch; the row "
                                "operations of ChunkCache.");
  mapped.def(py::init([](const std::string& path, int64_t offset, int64_t n, Arr<uint32_t> crcs, int64_t block) {
               if (crcs.ndim() != 1) throw std::invalid_argument("crcs: 1-D");
               return std::make_unique<MappedRows>(path, offset, n,
                                                   std::vector<uint32_t>(crcs.data(), crcs.data() + crcs.size()), block);
             }), py::arg("path"),
             py::arg("offset"), py::arg("n"), py::arg("crcs"), py::arg("block"),
             "n elements at byte offset (a multiple of 4) of the file, with the CRC-32 of each block of `block` "
             "elements; ValueError if they are not within it or the crcs do not fit, RuntimeError if it cannot be "
             "opened or mapped. missing(a, b): the blocks the rows touch whose CRC-32 does not match (each checked "
             "once); the row operations read checked blocks only.")
      .def("close", &MappedRows::close, "Unmap (later reads raise RuntimeError).")
      .def_property_readonly("closed", &MappedRows::closed);
  bind_row_ops(mapped);
  m.def("mark_mapped", [](const MappedRows& r45, const MappedRows& r23, Arr<int64_t> ip45, Arr<int64_t> ip23,
                          Arr<int64_t> voxels, py::array out, int64_t span23) -> py::tuple {
    check_bool(out, "out");
    if (voxels.ndim() != 1) throw std::invalid_argument("voxels: 1-D");
    const auto [layer, block] = mark_layers(r45, r23, ip45, ip23, voxels.data(), size_t(voxels.size()),
                                            static_cast<uint8_t*>(out.mutable_data()), int64_t(out.size()), span23);
    return py::make_tuple(layer, block);
  }, py::arg("rows45"), py::arg("rows23"), py::arg("indptr45"), py::arg("indptr23"), py::arg("voxels"),
     py::arg("out"), py::arg("span23"),
     "The OCQD of the voxels marked into out in one call, both layers mapped (db/database.py's ocqd_blocked): "
     "layer45's ids one by one, layer23's over span23 each. (-1, -1) when done; (layer 0 or 1, block) when a block "
     "fails its CRC-32; (layer, -1) when an id lies beyond out.");
  m.def("extract_mapped", [](Arr<int> kinds, Arr<double> poses, Arr<double> sizes, const VoxelGrid& vg,
                             py::array scqd, const MappedRows& r45, const MappedRows& r23, Arr<int64_t> ip45,
                             Arr<int64_t> ip23, int64_t span23) {
    const py::ssize_t m = kinds.size();
    check_shape(poses, {m, 4, 4}, "poses");
    check_shape(sizes, {m, 3}, "sizes");
    check_bool(scqd, "scqd", false);
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    std::vector<int64_t> vox = voxelize_all(kinds.data(), poses.data(), sizes.data(), size_t(m),
                                            Isometry3d::Identity(), vg);
    const auto t1 = clock::now();
    py::array blocked = grid_copy(scqd);
    const auto t2 = clock::now();
    const auto [layer, block] = mark_layers(r45, r23, ip45, ip23, vox.data(), vox.size(),
                                            static_cast<uint8_t*>(blocked.mutable_data()), int64_t(blocked.size()),
                                            span23);
    const auto t3 = clock::now();
    auto s = [](clock::time_point a, clock::time_point b) { return std::chrono::duration<double>(b - a).count(); };
    return py::make_tuple(blocked, to_numpy(std::move(vox)), layer, block,
                          py::make_tuple(s(t0, t1), s(t2, t3), s(t1, t2)));
  }, py::arg("kinds"), py::arg("poses"), py::arg("sizes"), py::arg("voxels"), py::arg("scqd"), py::arg("rows45"),
     py::arg("rows23"), py::arg("indptr45"), py::arg("indptr23"), py::arg("span23"),
     "A scene's extraction in one call, both layers mapped (db/database.py's extract): the voxels the primitives "
     "meet (voxelize_turned's, one identity turn), and a copy of scqd with their OCQD rows marked (mark_mapped's). "
     "Returns (blocked, voxel ids, layer, block, (voxelize, read, combine) seconds); layer and block as "
     "mark_mapped's.");
  m.def("crc32", [](py::buffer b) {
    py::buffer_info info = b.request();
    bool contiguous = true;     // C order: each stride the size of what it steps over
    for (py::ssize_t i = info.ndim - 1, want = info.itemsize; i >= 0; want *= info.shape[size_t(i)], --i)
      contiguous &= info.shape[size_t(i)] < 2 || info.strides[size_t(i)] == want;
    if (!contiguous) throw std::invalid_argument("crc32: a C-contiguous buffer");
    const void* p = info.ptr;
    const size_t n = size_t(info.size * info.itemsize);
    py::gil_scoped_release nogil;
    return crc32(p, n);
  }, py::arg("data"), "zlib's CRC-32 of a C-contiguous buffer's bytes (libdeflate).");
  m.def("indptr_ok", [](py::array_t<int64_t, py::array::c_style> ip, int64_t n_ids) {
    if (ip.ndim() != 1) throw std::invalid_argument("indptr_ok: ip must be 1-D");
    const int64_t* p = ip.data();
    const size_t n = size_t(ip.size());
    py::gil_scoped_release nogil;
    return indptr_ok(p, n, n_ids);
  }, py::arg("ip"), py::arg("n_ids"),
  "Whether ip (int64) indexes a CSR of n_ids elements: ip[0] == 0, ip[-1] == n_ids, never decreasing.");
  m.def("map_int64", [](const std::string& path, int64_t offset, int64_t n) {
    if (n <= 0 || offset < 0 || offset % 8 || n > INT64_MAX / 8) throw std::invalid_argument("map_int64: bad offset or size");
    FileMap fm;
    {
      py::gil_scoped_release nogil;
      fm = map_file(path, offset, n * 8, true, "map_int64");
    }
    auto* keep = new FileMap(fm);
    py::capsule owner(keep, [](void* p) {
      auto* m = static_cast<FileMap*>(p);
      ::munmap(m->base, m->len);
      delete m;
    });
    py::array_t<int64_t> a({py::ssize_t(n)}, {py::ssize_t(8)}, reinterpret_cast<const int64_t*>(fm.data), owner);
    py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;   // PROT_READ
    return a;
  }, py::arg("path"), py::arg("offset"), py::arg("n"),
  "n native int64 at byte offset (a multiple of 8) of the file, as a read-only array over a read-only map of "
  "it (released with the array; no descriptor kept). ValueError if they are not within the file, "
  "RuntimeError if it cannot be opened or mapped.");
  m.def("fletcher32", [](py::bytes b) {
    std::string s = b;
    return fletcher32(reinterpret_cast<const uint8_t*>(s.data()), s.size());
  }, "HDF5's Fletcher-32 checksum of the bytes.");
}
