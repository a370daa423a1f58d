"""Labels of the live lab in Brazilian Portuguese and English (the student picks; pt-BR first)."""

from __future__ import annotations

LANGS = {"pt": "Português (BR)", "en": "English"}

_T: dict[str, tuple[str, str]] = {
    # key: (pt-BR, en)
    "title": ("Maglev Lab — levitação magnética digital", "Maglev Lab — digital magnetic levitation"),
    "language": ("Idioma / Language", "Language / Idioma"),
    "tab_lab": ("Laboratório", "Lab"),
    "tab_controller": ("Controlador", "Controller"),
    "tab_reference": ("Referência", "Reference"),
    "tab_disturbance": ("Perturbações", "Disturbances"),
    "tab_plots": ("Gráficos", "Plots"),
    "tab_design": ("Projeto", "Design"),
    "preset": ("Experimento (preset)", "Experiment (preset)"),
    "time": ("Tempo", "Time"),
    "run": ("Rodar", "Run"),
    "pause": ("Pausar", "Pause"),
    "step": ("Passo", "Step"),
    "reset": ("Reiniciar", "Reset"),
    "step_hint": ("Passo: avança um período de amostragem 1/f0 (e pausa)",
                  "Step: advances one sampling period 1/f0 (and pauses)"),
    "time_scale": ("Escala de tempo (câmera lenta → tempo real)", "Time scale (slow motion → real time)"),
    "ref_regulation": ("Este controlador regula a posição em y0 = {y0} mm: não segue uma referência. "
                       "Use as perturbações (vibração da base, massa).",
                       "This controller regulates the position at y0 = {y0} mm: it follows no reference. "
                       "Use the disturbances (base vibration, mass)."),
    "pulse_force": ("Força do toque [mN] (+ para baixo)", "Poke force [mN] (+ downwards)"),
    "pulse_duration": ("Duração do toque [ms]", "Poke length [ms]"),
    "poke": ("Cutucar a esfera", "Poke the sphere"),
    "designed_gains": ("Voltar aos ganhos projetados", "Back to the designed gains"),
    "theorem": ("Teorema", "Theorem"),
    "export": ("Exportar", "Export"),
    "export_seconds": ("Últimos segundos", "Last seconds"),
    "export_csv": ("Baixar CSV", "Download CSV"),
    "export_json": ("Baixar JSON", "Download JSON"),
    "plot_x": ("Posição x e referência x_ref [mm]", "Position x and reference x_ref [mm]"),
    "plot_i": ("Corrente i e i_ref [A]", "Current i and i_ref [A]"),
    "plot_v": ("Tensão v e limites [V]", "Voltage v and limits [V]"),
    "plot_u": ("Sinal de controle u", "Control signal u"),
    "no_reference_regulator": ("Este controlador não segue uma referência: ele regula a esfera no ponto de operação"
                               " do projeto (y0). Tire-a de lá pelas perturbações.",
                               "This controller follows no reference: it regulates the sphere at the design's"
                               " operating point (y0). Move it off there with the disturbances."),
    "no_reference_open": ("Malha aberta: a bobina fica na tensão de equilíbrio v_e, não há referência a seguir.",
                          "Open loop: the coil stays at the equilibrium voltage v_e; there is no reference to follow."),
    "plots_freeze": ("Congelar os gráficos", "Freeze the plots"),
    "plots_freeze_hint": ("a simulação continua; nos gráficos parados, arraste para ampliar (duplo clique volta) e"
                          " passe o mouse para ler os valores",
                          "the simulation goes on; on the frozen plots drag to zoom (double click goes back) and"
                          " hover to read the values"),
    "plots_window": ("Janela dos gráficos", "Plot window"),
    "plots_compare": ("Comparar com a execução anterior", "Compare with the previous run"),
    "plots_compare_hint": ("ao mudar um ajuste, a posição de antes fica tracejada no gráfico de x (numa referência"
                           " periódica, na mesma fase)",
                           "when a setting changes, the position before it stays dashed on the x plot (with a"
                           " periodic reference, at the same phase)"),
    "plot_previous": ("anterior", "previous"),
    "plot_previous_was": ("antes ({what})", "before ({what})"),
    "plots_window_hint": ("segundos de tempo real mostrados (em câmera lenta, menos tempo simulado)",
                          "seconds of wall time shown (in slow motion, less simulated time)"),
    "spectrum_signal": ("Espectro do sinal", "Spectrum of signal"),
    "spectrum": ("Espectro de amplitude [dB] (últimos 2 s)", "Amplitude spectrum [dB] (last 2 s)"),
    "bode": ("Bode da malha (ganhos atuais) [dB]", "Loop Bode (current gains) [dB]"),
    "bode_phase": ("Fase da malha [°] (a linha: −180°)", "Loop phase [deg] (the line: -180 deg)"),
    "pm_line": ("Margem de fase PM = {pm}° em f_c = {fc} Hz, onde |L| = 0 dB: o atraso de fase que a malha"
                " ainda tolera antes de oscilar.",
                "Phase margin PM = {pm} deg at f_c = {fc} Hz, where |L| = 0 dB: the phase lag the loop still"
                " tolerates before it oscillates."),
    "pm_none": ("Margem de fase: |L| não cruza 0 dB nas frequências calculadas.",
                "Phase margin: |L| does not cross 0 dB over the frequencies computed."),
    "gm_pos": ("Margem de ganho GM = {gm} dB em f = {fp} Hz, onde a fase passa por −180°: o ganho pode crescer"
               " {gm} dB antes da instabilidade.",
               "Gain margin GM = {gm} dB at f = {fp} Hz, where the phase crosses -180 deg: the gain may grow"
               " by {gm} dB before the loop goes unstable."),
    "gm_neg": ("Margem de ganho GM = {gm} dB em f = {fp} Hz, onde a fase passa por −180° com |L| > 1: a malha é"
               " condicionalmente estável e fica instável se o ganho for reduzido em {agm} dB (uma planta instável"
               " em malha aberta, ou com dois integradores, pede um ganho mínimo).",
               "Gain margin GM = {gm} dB at f = {fp} Hz, where the phase crosses -180 deg with |L| > 1: the loop is"
               " conditionally stable and goes unstable if the gain is reduced by {agm} dB (a plant unstable in"
               " open loop, or with two integrators, needs a least gain)."),
    "gm_inf": ("Margem de ganho: a fase não passa por −180°, o ganho não tem limite por este critério.",
               "Gain margin: the phase never crosses -180 deg, no gain limit by this criterion."),
    "z_max": ("maior |z| = {z}: {verdict}", "largest |z| = {z}: {verdict}"),
    "z_stable": ("estável (todos dentro do círculo unitário)", "stable (all inside the unit circle)"),
    "z_unstable": ("INSTÁVEL (fora do círculo unitário)", "UNSTABLE (outside the unit circle)"),
    "zplane_title": ("Plano z: círculo unitário e polos de malha fechada", "z-plane: unit circle and closed-loop poles"),
    "zplane_in": ("estável", "stable"),
    "zplane_out": ("INSTÁVEL", "UNSTABLE"),
    "zplane_mapped": ("polos contínuos levados por z = e^(s·T0)", "continuous poles mapped by z = e^(s·T0)"),
    "zplane_mapped_one": ("{name}, levado por e^(s·T0)", "{name}, mapped by e^(s·T0)"),
    "poles": ("Polos de malha fechada", "Closed-loop poles"),
    "step_figures": ("Resposta ao degrau", "Step response"),
    "full": ("O laboratório está cheio ({n} sessões). Tente mais tarde.",
             "The lab is full ({n} sessions). Try again later."),
    "full_browser": ("Este navegador já tem {n} laboratórios abertos. Feche uma aba e recarregue esta página.",
                     "This browser has {n} labs open already. Close a tab and reload this page."),
    "full_address": ("Este endereço já tem {n} laboratórios abertos. Feche uma aba e recarregue esta página.",
                     "This address has {n} labs open already. Close a tab and reload this page."),
    "not_issued": ("Este endereço de laboratório não é válido aqui. Abra o laboratório pela página inicial.",
                   "This lab address is not valid here. Open the lab from the home page."),
    "status": ("Estado", "Status"),
    "tracking": ("seguindo a referência", "tracking"),
    "saturated": ("tensão saturada", "voltage saturated"),
    "off_reference": ("longe da referência", "away from the reference"),
    "on_coil": ("encostada na bobina", "resting on the coil"),
    "fell": ("no fim de curso (caiu)", "at the end of travel (fell)"),
    "diverged": ("divergiu — aperte Reiniciar", "diverged — press Reset"),
    "law_stopped": ("a sua lei deu um valor não finito (divisão por zero? raiz ou log de negativo?) — corrija e"
                    " aperte Reiniciar", "your law gave a non-finite value (a division by zero? the square root or"
                    " log of a negative number?) — mend it and press Reset"),
    "law_help": ("Escreva a equação de diferenças que o processador roda a cada amostra. Entradas: `x` [m] e `i` [A]"
                 " amostrados, a referência `r`, `t`, `T0` e os parâmetros `m k g R L1 D f_e x_min v_max`. Estados:"
                 " `state e1 = 0` no topo. Funções: `min max abs sqrt exp log sin cos tanh clip sign`;"
                 " `a if c else b`. A saída é saturada em ±v_max.",
                 "Write the difference equation the processor runs every sample. Inputs: the sampled `x` [m] and"
                 " `i` [A], the reference `r`, `t`, `T0` and the parameters `m k g R L1 D f_e x_min v_max`."
                 " States: `state e1 = 0` at the top. Functions: `min max abs sqrt exp log sin cos tanh clip sign`;"
                 " `a if c else b`. The output is saturated at ±v_max."),
    "law_apply": ("Aplicar", "Apply"),
    "law_wait": ("aguarde {s} s entre duas leis novas (compilar uma ocupa o servidor da turma)",
                 "wait {s} s between two new laws (compiling one takes the class's server)"),
    "law_example": ("Exemplo", "Example"),
    "law_remove": ("Voltar ao controlador do preset", "Back to the preset's controller"),
    "law_actions": ("Lei", "Law"),
    "law_in_use": ("**Em uso:** a sua lei ({n} linhas, define {out})", "**In use:** your law ({n} lines, sets {out})"),
    "law_builtin": ("**Em uso:** o controlador do preset. Escreva uma lei e aperte Aplicar, ou carregue o Exemplo.",
                    "**In use:** the preset's controller. Write a law and press Apply, or load the Example."),
    "law_refused": ("**Lei recusada** (a anterior continua rodando):", "**Law refused** (the previous one keeps running):"),
    "law_example_loaded": ("Exemplo carregado no editor: aperte Aplicar para rodá-lo.",
                           "Example loaded into the editor: press Apply to run it."),
    "paused": ("pausado", "paused"),
    "idle_paused": ("pausado por inatividade — aperte Rodar", "paused for inactivity — press Run"),
    "cpu_limited": ("⏱ {pct} do tempo escolhido: estes ajustes pedem mais CPU do que uma sessão pode usar",
                    "⏱ {pct} of the chosen speed: these settings need more CPU than one session may use"),
    "problem": ("Valor recusado", "Value refused"),
    "coil": ("bobina", "coil"),
    "ref_marker": ("referência", "reference"),
    "eq_marker": ("equilíbrio de projeto", "design equilibrium"),
    "design_wait": ("calculando o projeto…", "computing the design…"),
    "design_failed": ("projeto indisponível", "design unavailable"),
    "paper_check": ("Conferência com a fonte (valores impressos × calculados aqui)",
                    "Check against the source (printed × computed here)"),
    "pc_quantity": ("Grandeza", "Quantity"),
    "pc_printed": ("Impresso", "Printed"),
    "pc_ours": ("Nosso", "Ours"),
    "pc_why": ("Qual está certo e por quê", "Which is right and why"),
    "design_concealed": ("Nesta etapa os valores do projeto ficam ocultos: calcule-os você mesmo(a). Eles aparecem na próxima etapa.",
                         "In this step the design's values are hidden: compute them yourself. They appear in the next step."),
    "design_hidden": ("oculto nesta etapa", "hidden in this step"),
    "tab_measure": ("Medições", "Measurements"),
    "measure_wait": ("medindo…", "measuring…"),
    "measure_what": ("Medição", "Measurement"),
    "measure_value": ("Valor", "Value"),
    "window": ("Janela de medição", "Measurement window"),
    "window_from": ("Janela: de t [s]", "Window: from t [s]"),
    "window_to": ("até t [s] (0: agora)", "to t [s] (0: now)"),
    "window_to_hint": ("0: até o instante atual", "0: up to now"),
    "window_set": ("Usar esta janela", "Use this window"),
    "window_now": ("Zerar: medir a partir de agora", "Reset: measure from now"),
    "window_all": ("Desde t = 0", "Since t = 0"),
    "window_bad": ("o fim da janela deve ser maior que o início", "the window must end after it starts"),
    "window_shown": ("Janela: de t = {t0} s até t = {t1} s", "Window: from t = {t0} s to t = {t1} s"),
    "window_gone": ("A janela começa em t = {t} s, que já saiu do registro desta sessão: aperte Reiniciar e meça de novo.",
                    "The window starts at t = {t} s, which has left this session's record: press Reset and measure again."),
    "window_not_yet": ("A simulação ainda não chegou a t = {t} s: deixe rodar.",
                       "The simulation has not reached t = {t} s yet: let it run."),
    "locked_hint": ("🔒 travado nesta etapa do roteiro", "🔒 locked in this worksheet step"),
    "locked": ("travado nesta etapa do roteiro", "locked in this worksheet step"),
    "numbers_hint": ("números separados por ponto e vírgula, ex.: -12; -15; -20 (vazio: o projetado)",
                     "numbers separated by semicolons, e.g. -12; -15; -20 (empty: the designed ones)"),
    "one_number": ("escreva um só número (vazio: o projetado)", "write one number (empty: the designed one)"),
    "ref_none": ("Este laboratório não segue uma referência de posição.", "This lab follows no position reference."),
    "loop_inner": ("malha interna", "inner loop"),
    "loop_outer": ("malha externa", "outer loop"),
    "nyquist": ("Nyquist do controlador f0/2", "controller Nyquist f0/2"),
    # the design report's names of its pole sets and Bode figures (shown in the Projeto tab)
    "name_inner_analog": ("malha interna, contínua (s)", "inner loop, continuous (s)"),
    "name_inner_discrete_z": ("malha interna, digital (z)", "inner loop, digital (z)"),
    "name_outer_analog": ("malha externa, contínua (s)", "outer loop, continuous (s)"),
    "name_closed_loop": ("malha fechada (s)", "closed loop (s)"),
    "name_closed_loop_digital_z": ("malha fechada, digital (z)", "closed loop, digital (z)"),
    "name_observer": ("observador (s)", "observer (s)"),
    "name_observer_digital_z": ("observador, digital (z)", "observer, digital (z)"),
    "name_at_operating_point": ("no ponto de operação (s)", "at the operating point (s)"),
    "name_outer_bode": ("malha externa aberta", "outer open loop"),
    "name_input_loop_bode": ("malha aberta na entrada da planta", "open loop at the plant input"),
    "name_outer_step": ("degrau da malha externa", "outer-loop step"),
    "name_step": ("degrau", "step"),
    # the signals of a record, as an export's header names them
    "sig_t": ("tempo", "time"),
    "sig_x": ("posição da esfera", "sphere position"),
    "sig_x_ref": ("referência de posição", "position reference"),
    "sig_c": ("velocidade da esfera", "sphere velocity"),
    "sig_i": ("corrente da bobina", "coil current"),
    "sig_i_ref": ("referência de corrente", "current reference"),
    "sig_v": ("tensão aplicada", "applied voltage"),
    "sig_u": ("sinal de controle u", "control signal u"),
    "sig_x_f": ("posição filtrada", "filtered position"),
    "sig_i_f": ("corrente filtrada (anti-aliasing)", "filtered current (anti-aliasing)"),
    "sig_f_d": ("força de perturbação", "disturbance force"),
    "sig_e_a": ("erro de tensão (saturação)", "voltage error (saturation)"),
    "sig_e_x": ("erro de posição", "position error"),
    "sig_e_i": ("erro de corrente", "current error"),
    "sig_x_hat": ("posição estimada", "estimated position"),
    "sig_i_hat": ("corrente estimada", "estimated current"),
    "sig_c_hat": ("velocidade estimada", "estimated velocity"),
    "sig_e_c": ("erro de velocidade estimada", "velocity estimation error"),
    "sig_w": ("força externa", "external force"),
    "sig_u_cmd": ("u calculado (antes do limite)", "computed u (before the limit)"),
    "sig_i_sq": ("corrente ao quadrado", "squared current"),
    "sig_x1": ("posição relativa x1", "relative position x1"),
    "sig_contact": ("contato (0 livre, 1 bobina, 2 fim de curso)", "contact (0 free, 1 coil, 2 end of travel)"),
    "export_head": ("Maglev Lab {version}: exportação da sessão, experimento {preset}",
                    "Maglev Lab {version}: session export, experiment {preset}"),
    "export_when": ("hora (UTC): {when}; tempo simulado: {time} s; f0 = {f0} Hz; semente = {seed}",
                    "time (UTC): {when}; simulated time: {time} s; f0 = {f0} Hz; seed = {seed}"),
    "export_changed": ("alterado: {changes}", "changed: {changes}"),
    "export_unchanged": ("alterado: nada (o experimento como fornecido)", "changed: nothing (the experiment as shipped)"),
    "export_columns": ("colunas: {columns}", "columns: {columns}"),
}


def name_of(key: str, lang: str) -> str:
    """A design report's name (a pole set, a figure) in the student's language; unknown names as they are."""
    return t("name_" + key, lang) if ("name_" + key) in _T else key


def t(key: str, lang: str, **fmt) -> str:
    pt, en = _T.get(key, (key, key))
    text = en if lang == "en" else pt
    return text.format(**fmt) if fmt else text


def lang_from_header(accept_language: str | None) -> str:
    """'pt' unless the browser prefers English (Brazilian classrooms first)."""
    if not accept_language:
        return "pt"
    first = accept_language.split(",")[0].strip().lower()
    return "en" if first.startswith("en") else "pt"
