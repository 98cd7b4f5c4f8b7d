#pragma once
// The ranks of an MPI job as lhvis' Ranks (session/ranks.hpp): MPI_Reduce / MPI_Allreduce,
// MPI_Bcast, MPI-IO (MPI_File_write_at) for the shared outputs. The only code that includes MPI.
#include <memory>

#include "session/ranks.hpp"

namespace lhvis {

// Whether this process was started by mpirun/mpiexec (an MPI launcher's environment), so that
// `lhvis analyze` initialises MPI only then.
bool launchedByMpi();

// Initialises MPI (MPI_Init_thread, funnelled) for the lifetime of the returned object; its
// Ranks is MPI_COMM_WORLD. MPI_Finalize at destruction.
class MpiSession {
 public:
  MpiSession();
  ~MpiSession();
  Ranks& ranks();
  // Ends every rank of the job (MPI_Abort) with status: for a rank that cannot reach the others.
  [[noreturn]] static void abortAll(int status);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lhvis
