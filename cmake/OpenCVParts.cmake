# Debian's libopencv-{core,imgproc}-dev ship headers and libraries but no
# OpenCVConfig.cmake (that comes with the whole libopencv-dev, which pulls in
# GTK and Qt). Import the two modules by hand as opencv::parts. (No
# imgcodecs: its Debian package pulls in GDAL, Mesa, ...; PNGs are written
# with libpng, physics/png.h.)
find_path(OPENCV_PARTS_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
add_library(opencv_parts INTERFACE)
target_include_directories(opencv_parts SYSTEM INTERFACE ${OPENCV_PARTS_INCLUDE_DIR})
foreach(part imgproc core)
  find_library(OPENCV_${part}_LIBRARY opencv_${part} REQUIRED)
  target_link_libraries(opencv_parts INTERFACE ${OPENCV_${part}_LIBRARY})
endforeach()
add_library(opencv::parts ALIAS opencv_parts)
