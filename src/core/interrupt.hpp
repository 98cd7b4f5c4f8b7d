#pragma once
// Interruption of the whole process. A program that calls installInterruptHandlers() has SIGINT
// and SIGTERM set the process' cancel token (the handler only stores an atomic flag); every
// ProgressStage polls that token besides its TaskContext's own, so a running job throws
// CancelledError at its next check and unwinds, and the destructors remove its temporary files
// (AtomicFile). A second signal while the first is being handled ends the process at once.
#include "core/progress.hpp"

namespace lhvis {

// The process-wide token (never set unless installInterruptHandlers() was called, or a caller
// cancels it itself).
CancelToken& processCancelToken();
// Whether the process token is set.
inline bool processInterrupted() { return processCancelToken().isCancelled(); }
// Throws CancelledError when the process token is set (for loops that have no ProgressStage).
void checkInterrupted();
// The signal that set the process token (SIGINT, SIGTERM), 0 if none.
int interruptSignal();
// Installs the SIGINT and SIGTERM handlers (idempotent).
void installInterruptHandlers();

}  // namespace lhvis
