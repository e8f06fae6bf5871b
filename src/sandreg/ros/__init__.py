"""ROS 2: sandreg as a node (``sandreg ros``; the ``ros`` extra) and the conversions between
ROS messages' data and sandreg's maps and routes (:mod:`sandreg.ros.convert`, no ROS needed).
"""
