#pragma once
// Writing files whose payload is produced in pieces (issue 15: volumes larger than memory): a NRRD
// written slab by slab with writeNrrd's bytes, and phantoms written slab by slab.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>

#include "core/phantom.hpp"
#include "core/progress.hpp"
#include "io/writers.hpp"

namespace lhvis {

// A NRRD file (attached header) whose payload is written in pieces: either append() in order
// (raw or gzip), or writeAt() at any offset in any order from any thread (raw only); one writer
// uses one of the two. The committed file is byte-identical to writeNrrd(path, the array with its
// data, {encoding}) (tests/test_slab_io.cpp, for any split of the payload). Atomic as writeNrrd is:
// the file appears at path only at commit(); a writer destroyed without commit removes its
// temporary file.
class StreamedNrrdWriter {
 public:
  // Opens the temporary file next to path and writes nrrdHeaderText(description, encoding);
  // description's data and stride are not used (the payload is dense, native little-endian).
  // Throws InputError when the folder is not writable.
  StreamedNrrdWriter(std::filesystem::path path, const NrrdArray& description, NrrdEncoding encoding);
  ~StreamedNrrdWriter();
  StreamedNrrdWriter(const StreamedNrrdWriter&) = delete;
  StreamedNrrdWriter& operator=(const StreamedNrrdWriter&) = delete;

  // The payload's size: the product of the axes' sizes times the voxel size.
  uint64_t payloadBytes() const;
  // The header's size: where the payload starts in the file.
  uint64_t headerBytes() const;
  // Appends the payload's next bytes (compressed as they come for gzip, writeNrrd's blocks).
  // Throws InputError on a write error (disk full), std::logic_error past payloadBytes(), after
  // writeAt() or after commit().
  void append(const void* data, std::size_t bytes);
  // Writes payload bytes [payloadOffset, payloadOffset + bytes) in place (pwrite). Raw encoding
  // only; thread-safe. Throws InputError on a write error, std::logic_error for gzip, a range past
  // payloadBytes(), after append() or after commit().
  void writeAt(uint64_t payloadOffset, const void* data, std::size_t bytes);
  // Checks that every payload byte was written (append: exactly payloadBytes() in all; writeAt:
  // the written ranges cover the payload), ends the gzip stream and renames the temporary file
  // onto path. Throws std::logic_error when bytes are missing (the writer stays uncommitted),
  // InputError when the file cannot be written.
  void commit();
  // The same with the header of header instead of the description's (the same type and sizes):
  // for a header that depends on the payload (labels.nrrd's segments name each label's voxel
  // count and extent). Append mode; the compressed payload is copied behind the new header.
  void commit(const NrrdArray* header);
  // The temporary file, e.g. for other processes (a future MPI build) that write parts of a raw
  // payload themselves at headerBytes() + offset; declare those with markWrittenElsewhere.
  const std::filesystem::path& temporaryPath() const;
  // Counts payload bytes [payloadOffset, payloadOffset + bytes) as written (by another writer of
  // temporaryPath()) for commit()'s check, as a writeAt() would. Raw only; thread-safe; throws
  // std::logic_error as writeAt does.
  void markWrittenElsewhere(uint64_t payloadOffset, uint64_t bytes);

 private:
  struct State;
  std::unique_ptr<State> s_;
};

// Writes the phantom as a detached-header NRRD: the header at nhdr (".nhdr"), the voxels raw,
// little-endian, in the file of the same name ending ".raw" next to it ("data file: big.raw").
// The header holds the fields writeVolume's .nrrd phantom files hold (nrrdHeaderText of the same
// array), raw encoding and the data file. The voxels are generated and written slab by slab
// (makePhantomSlices), never more than about 256 MiB of them at once; progress is the stage
// "phantom", a unit per slice. Both files appear only when both are complete (atomic, the data
// file first). readVolume(nhdr) gives exactly makePhantom(o). Throws OptionError as makePhantom
// does, InputError for another extension or a folder that cannot be written, CancelledError.
void writePhantomStreamed(const PhantomOptions& o, const std::filesystem::path& nhdr, const TaskContext& ctx = {});

}  // namespace lhvis
