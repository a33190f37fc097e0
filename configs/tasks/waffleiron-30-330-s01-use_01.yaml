# Waffleiron-300: DexMachina-comparison clip (paper, Table "ARCTIC demonstrations used in the four-hand comparison")
name: waffleiron-30-330-s01-use_01
label: Waffleiron-300
group: dexmachina
object: waffleiron
sequence: s01/waffleiron_use_01
start: 30
end: 330
motion_speed: 1.0
