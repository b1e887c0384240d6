# base: small project-wide pieces with no domain in them: the status macros, the flag parser
# every command and main uses, writing a file whole (temporary file and rename), a thread's CPU
# time, the batch-memory settings of the long-running processes, and NumPy's .npy and .npz
# (zip) files.
add_library(erpo_base command_line.cc cpu_time.cc file_write.cc npy.cc sha256.cc zip_archive.cc)
add_library(erpo::base ALIAS erpo_base)
target_include_directories(erpo_base PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(erpo_base PUBLIC absl::status absl::statusor absl::strings PRIVATE ZLIB::ZLIB OpenSSL::Crypto)

# `--metrics-listen`: the address check and the /metrics endpoint (prometheus-cpp's pull
# exposer, on civetweb) of erpo-coordinator and erpo-worker. A target of its own so that only
# they, and the tests, link an HTTP server.
add_library(erpo_metrics_endpoint metrics_endpoint.cc)
add_library(erpo::metrics_endpoint ALIAS erpo_metrics_endpoint)
target_include_directories(erpo_metrics_endpoint PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(erpo_metrics_endpoint PUBLIC prometheus-cpp::core absl::status absl::statusor absl::strings
                      PRIVATE prometheus-cpp::pull Threads::Threads)

# `--log-format text|json` of erpo-coordinator and erpo-worker: spdlog's lines or one JSON
# object per line.
add_library(erpo_log_format log_format.cc)
add_library(erpo::log_format ALIAS erpo_log_format)
target_include_directories(erpo_log_format PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(erpo_log_format PUBLIC spdlog::spdlog absl::status absl::statusor absl::strings)
