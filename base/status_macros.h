#ifndef ERPO_BASE_STATUS_MACROS_H_
#define ERPO_BASE_STATUS_MACROS_H_

// Project-local status helpers: Debian 12's Abseil (20220623) ships none of its own.

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define ERPO_STATUS_CONCAT_INNER(a, b) a##b
#define ERPO_STATUS_CONCAT(a, b) ERPO_STATUS_CONCAT_INNER(a, b)

// Returns from the enclosing function when `expr` (an absl::Status) is not OK.
#define ERPO_RETURN_IF_ERROR(expr)             \
  do {                                         \
    const absl::Status erpo_status_ = (expr);  \
    if (!erpo_status_.ok()) return erpo_status_; \
  } while (false)

// `ERPO_ASSIGN_OR_RETURN(auto x, F());` assigns the value of an absl::StatusOr or returns its
// error from the enclosing function.
#define ERPO_ASSIGN_OR_RETURN(lhs, expr) \
  ERPO_ASSIGN_OR_RETURN_IMPL(ERPO_STATUS_CONCAT(erpo_statusor_, __LINE__), lhs, expr)
#define ERPO_ASSIGN_OR_RETURN_IMPL(statusor, lhs, expr) \
  auto statusor = (expr);                               \
  if (!statusor.ok()) return std::move(statusor).status(); \
  lhs = *std::move(statusor)

#endif  // ERPO_BASE_STATUS_MACROS_H_
