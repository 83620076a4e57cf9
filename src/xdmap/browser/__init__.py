"""The frame browser: a self-contained HTML page per sequence (results/browser/{seq}/index.html)
that shows frames of the sequence layer by layer, offline (no server, no network).

Written by :func:`xdmap.browser.build.build_browser` (rule frame_browser):

  index.html, browser.js, browser.css   the page (package data, copied as is)
  index.js      ``XDMAP_INDEX = {...}``: the frames (time, split, IoU per class and layer, the
                LiDAR pose), the layers, the class colours and colour maps, the map's elements,
                the car's path and the test areas, and the layout of the per-frame data
  tiles/{frame:06d}/{layer}.png   one RGBA PNG per frame and range-image layer, loaded when the
                frame is shown (label layers are transparent where they hold background)
  frames/{frame:06d}.js   ``XDMAP.frameData(frame, "<base64>")``: the frame's data for the hover
                read-out and the bird's-eye view, zlib-compressed (DecompressionStream("deflate")):
                per pixel the range (cm), the class and instance of each label layer; per point
                x, y (dm, LiDAR frame), its pixel and its class in each label layer

Layers: range, intensity, truth (synthetic drives), the XD-MAP labels of the chosen variant, B1,
B2, the 2D model's prediction (evaluated test frames, where a 2D semantic model of the variant
was trained), and the camera view's edge. Script tags and images load from file:// where a
fetch would not, so the page opens from disk in any browser.
"""
