# ctest readme_cpp_downstream (cmake -P): the README's C++ snippet built as a newcomer would, in a
# project of its own whose only rrnn lines are the README's ```cmake block, against this build
# installed to a scratch prefix. It fails if the install, the configure, the build or the
# program fails. Inputs: RRNN_BUILD_DIR, RRNN_README, WORK_DIR, GENERATOR, CXX.
cmake_minimum_required(VERSION 3.20)

function(readme_block language out)
  file(READ "${RRNN_README}" text)
  string(FIND "${text}" "```${language}\n" begin)
  if(begin EQUAL -1)
    message(FATAL_ERROR "README.md has no ```${language} block")
  endif()
  string(LENGTH "```${language}\n" skip)
  math(EXPR begin "${begin} + ${skip}")
  string(SUBSTRING "${text}" ${begin} -1 text)
  string(FIND "${text}" "\n```" end)
  string(SUBSTRING "${text}" 0 ${end} text)
  set(${out} "${text}" PARENT_SCOPE)
endfunction()

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE status OUTPUT_VARIABLE output
                  ERROR_VARIABLE output)
  if(NOT status EQUAL 0)
    string(REPLACE ";" " " command "${ARGN}")
    message(FATAL_ERROR "${command}\nfailed (${status}):\n${output}")
  endif()
  message(STATUS "${output}")
endfunction()

readme_block(cpp snippet)
readme_block(cmake lines)
if(NOT lines MATCHES "find_package\\(rrnn" OR
   NOT lines MATCHES "target_link_libraries\\(([A-Za-z0-9_]+)")
  message(FATAL_ERROR "README.md's first ```cmake block has no find_package(rrnn ...) and "
                      "target_link_libraries(<target> ...):\n${lines}")
endif()
set(target "${CMAKE_MATCH_1}")

file(REMOVE_RECURSE "${WORK_DIR}")
run(${CMAKE_COMMAND} --install "${RRNN_BUILD_DIR}" --prefix "${WORK_DIR}/prefix")
# The project: the README's block verbatim when it is a whole CMakeLists.txt (it declares the
# project and the executable), else the executable its lines name, then its lines verbatim.
file(WRITE "${WORK_DIR}/src/main.cpp" "${snippet}\n")
if(lines MATCHES "add_executable\\(" AND lines MATCHES "project\\(")
  file(WRITE "${WORK_DIR}/src/CMakeLists.txt" "${lines}\n")
else()
  file(WRITE "${WORK_DIR}/src/CMakeLists.txt"
       "cmake_minimum_required(VERSION 3.20)\nproject(${target} LANGUAGES CXX)\n"
       "add_executable(${target} main.cpp)\n${lines}\n")
endif()
run(${CMAKE_COMMAND} -S "${WORK_DIR}/src" -B "${WORK_DIR}/build" -G "${GENERATOR}"
    "-DCMAKE_CXX_COMPILER=${CXX}" -DCMAKE_BUILD_TYPE=Release
    "-DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix")
run(${CMAKE_COMMAND} --build "${WORK_DIR}/build")
run("${WORK_DIR}/build/${target}")
