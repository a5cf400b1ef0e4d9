<!-- Shared textures and materials of the scenes: builtin (procedural) textures only, no image files.
     The van's own materials live in models/van/van.xml (names start with van_). -->
<mujoco>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.74 0.80 0.88" rgb2="0.22 0.25 0.30"
             width="512" height="512"/>

    <!-- test cell: 1 m floor tiles with grout lines, concrete pit, hazard edging, cell walls -->
    <texture name="cell_floor" type="2d" builtin="checker" rgb1="0.46 0.47 0.49" rgb2="0.38 0.39 0.41"
             mark="edge" markrgb="0.27 0.27 0.29" width="512" height="512"/>
    <material name="cell_floor" texture="cell_floor" texrepeat="0.5 0.5" texuniform="true" reflectance="0.06"/>
    <texture name="pit_concrete" type="2d" builtin="flat" rgb1="0.52 0.52 0.5" mark="random" random="0.08"
             markrgb="0.36 0.36 0.35" width="256" height="256"/>
    <material name="pit_concrete" texture="pit_concrete" texrepeat="2 2" texuniform="true"/>
    <texture name="hazard" type="2d" builtin="checker" rgb1="1 0.78 0" rgb2="0.07 0.07 0.07"
             width="64" height="64"/>
    <material name="hazard" texture="hazard" texrepeat="4 4" texuniform="true"/>
    <material name="cell_wall" rgba="0.78 0.79 0.8 1" specular="0.1"/>

    <!-- dyno machinery: striped drums so that their spin shows, absorber and fan housings, straps -->
    <texture name="roller_drum" type="2d" builtin="checker" rgb1="0.74 0.75 0.77" rgb2="0.22 0.22 0.24"
             width="256" height="256"/>
    <material name="roller_drum" texture="roller_drum" texrepeat="6 2" specular="0.8" shininess="0.7"/>
    <material name="roller_stripe" rgba="1 0.72 0 1" emission="0.3"/>
    <material name="roller_shaft" rgba="0.5 0.51 0.53 1" specular="0.8" shininess="0.7"/>
    <material name="machine" rgba="0.12 0.3 0.58 1" specular="0.4" shininess="0.5"/>
    <material name="machine_dark" rgba="0.16 0.17 0.19 1" specular="0.2"/>
    <material name="strap" rgba="1 0.5 0.02 1" specular="0.2"/>
    <material name="anchor" rgba="0.28 0.28 0.3 1" specular="0.6"/>
    <material name="chock" rgba="1 0.82 0.05 1"/>

    <!-- road: asphalt with aggregate speckle and tile joints, lane lines, verge -->
    <texture name="asphalt" type="2d" builtin="checker" rgb1="0.2 0.2 0.21" rgb2="0.25 0.25 0.26" mark="random"
             random="0.03" markrgb="0.4 0.4 0.4" width="512" height="512"/>
    <material name="asphalt" texture="asphalt" texrepeat="0.2 0.2" texuniform="true"/>
    <material name="lane_line" rgba="0.95 0.95 0.92 1" emission="0.1"/>
    <texture name="verge" type="2d" builtin="checker" rgb1="0.22 0.42 0.16" rgb2="0.26 0.47 0.19" mark="random"
             random="0.05" markrgb="0.32 0.52 0.22" width="512" height="512"/>
    <material name="verge" texture="verge" texrepeat="0.25 0.25" texuniform="true"/>
    <material name="post" rgba="0.95 0.95 0.95 1"/>
    <material name="reflector" rgba="0.95 0.1 0.05 1" emission="0.4"/>
  </asset>
</mujoco>
