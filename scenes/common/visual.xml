<!-- Shared <visual> settings of the scenes (dm_control suite/common pattern). -->
<mujoco>
  <visual>
    <!-- offscreen buffer large enough for 1080p video: mujoco.Renderer never exceeds it -->
    <global offwidth="1920" offheight="1080" azimuth="-120" elevation="-18"/>
    <headlight ambient="0.22 0.22 0.22" diffuse="0.35 0.35 0.35" specular="0.1 0.1 0.1"/>
    <quality shadowsize="4096" offsamples="4"/>
    <map znear="0.01" zfar="800" shadowclip="3" haze="0.15"/>
    <rgba haze="0.72 0.76 0.82 1"/>
  </visual>
</mujoco>
