<!-- The vehicle of cf2.xml in a viewable scene (MuJoCo Menagerie convention: scene.xml includes the
     model and adds floor, light and camera). Open with: python -m mujoco.viewer --mjcf=models/scene.xml
     The floor lies under the collision box (half-height 0.015 m) so the vehicle rests on it at qpos0;
     the "hover" keyframe lifts it to 0.5 m (it falls back down: the viewer applies no controller). -->
<mujoco model="cf2 scene">
  <include file="cf2.xml"/>

  <statistic center="0 0 0.05" extent="0.3" meansize="0.02"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="135" elevation="-25"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="2 2"
      reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 -0.015" material="groundplane"/>
    <camera name="chase" mode="targetbody" target="cf2" pos="-0.35 -0.35 0.25"/>
  </worldbody>
</mujoco>
