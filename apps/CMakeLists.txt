# SPDX-License-Identifier: MIT
# SPDX-FileCopyrightText: libsnow developers
# apps/common/ holds what every CLI shares (error-to-exit-code mapping, log sink, argument helpers).
# Each other folder apps/<name>/ with a main.cpp is one executable <name>, written to build/bin/.
file(GLOB common_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/common/*.cpp)
add_library(snow_app_common STATIC ${common_sources})
snow_target_settings(snow_app_common)
# src/ for the header-only writer helper detail/json_text.hpp (apps/common/json_text.hpp).
target_include_directories(snow_app_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src)
# Apps read and write images and JSON; the library keeps OpenCV's codecs and nlohmann private.
target_link_libraries(snow_app_common PUBLIC snow::snow opencv_imgproc opencv_imgcodecs
                                             nlohmann_json::nlohmann_json)

file(GLOB snow_app_dirs LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
set(snow_apps "")
foreach(dir ${snow_app_dirs})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/main.cpp)
    get_filename_component(app ${dir} NAME)
    file(GLOB app_sources CONFIGURE_DEPENDS ${dir}/*.cpp)
    add_executable(${app} ${app_sources})
    snow_target_settings(${app})
    target_link_libraries(${app} PRIVATE snow::snow snow_app_common)
    install(TARGETS ${app} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
    list(APPEND snow_apps ${app})
  endif()
endforeach()
set_property(GLOBAL PROPERTY SNOW_APP_TARGETS ${snow_apps})
