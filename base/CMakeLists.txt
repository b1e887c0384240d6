# base: small project-wide pieces with no domain in them: the status macros, the flag parser
# every command and main uses, writing a file whole (temporary file and rename), and the
# batch-memory settings of the long-running processes, and NumPy's .npy and .npz (zip) files.
add_library(erpo_base command_line.cc file_write.cc npy.cc sha256.cc zip_archive.cc)
add_library(erpo::base ALIAS erpo_base)
target_include_directories(erpo_base PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(erpo_base PUBLIC absl::status absl::statusor absl::strings PRIVATE ZLIB::ZLIB OpenSSL::Crypto)
